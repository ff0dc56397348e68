#include "core/model/linear_fit.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace dynamem {
namespace {

// Grows `v` to at least n elements; never shrinks capacity, so a warm buffer does not allocate.
template <typename T>
T* Grow(std::vector<T>* v, size_t n) {
  if (v->size() < n) v->resize(n);
  return v->data();
}

// Distinct input rows among `x_rows` (exact comparison), for the duplicate-point diagnosis.
int CountDistinctRows(absl::Span<const double* const> x_rows, int dim) {
  int distinct = 0;
  for (size_t i = 0; i < x_rows.size(); ++i) {
    bool seen = false;
    for (size_t m = 0; m < i && !seen; ++m) {
      seen = std::equal(x_rows[i], x_rows[i] + dim, x_rows[m]);
    }
    if (!seen) ++distinct;
  }
  return distinct;
}

}  // namespace

bool LinearFit::Compute(absl::Span<const double* const> x_rows,
                        absl::Span<const double* const> y_rows, absl::Span<const double> x_q,
                        int output_dim) {
  assert(x_rows.size() == y_rows.size() && output_dim >= 1);
  k_ = static_cast<int>(x_rows.size());
  dx_ = static_cast<int>(x_q.size());
  dy_ = output_dim;
  failure_ = FitFailure::kNone;
  const int k = k_;
  std::copy(x_q.begin(), x_q.end(), Grow(&x_q_, dx_));
  int* column_of_input = Grow(&column_of_input_, dx_);
  int* input_of_column = Grow(&input_of_column_, dx_);

  // Keep the inputs that vary over the rows.
  int kept = 0;
  for (int i = 0; i < dx_; ++i) {
    double lo = 0.0, hi = 0.0;
    for (int r = 0; r < k; ++r) {
      const double d = x_rows[r][i] - x_q[i];
      lo = r == 0 ? d : std::min(lo, d);
      hi = r == 0 ? d : std::max(hi, d);
    }
    const bool constant = hi - lo <= kRankTolerance * std::max(std::fabs(lo), std::fabs(hi));
    column_of_input[i] = constant ? -1 : kept;
    if (!constant) input_of_column[kept++] = i;
  }
  p_ = kept + 1;
  if (kept == 0) {
    failure_ = FitFailure::kInputsConstant;
    return false;
  }
  if (k < p_ + 1) {
    failure_ = FitFailure::kTooFewRows;
    return false;
  }

  // Column-major [X - x_q (kept columns), 1 | Y], leading dimension K: each reflector works on
  // contiguous columns. A row-major variant with 64-byte aligned rows measured 1.4x slower for
  // the pendulum and two-link shapes and 1.25x faster for the humanoid one; the small shapes are
  // the thesis' working points, so column-major it is.
  const int p = p_;
  const int ncols = p + dy_;
  double* a = Grow(&a_, static_cast<size_t>(k) * ncols);
  double* tau = Grow(&tau_, p);
  double* column_norm = Grow(&column_norm_, p);
  for (int c = 0; c < kept; ++c) {
    const int i = input_of_column[c];
    double* col = a + c * k;
    double norm2 = 0.0;
    for (int r = 0; r < k; ++r) {
      col[r] = x_rows[r][i] - x_q[i];
      norm2 += col[r] * col[r];
    }
    column_norm[c] = std::sqrt(norm2);
  }
  std::fill(a + kept * k, a + p * k, 1.0);
  column_norm[kept] = std::sqrt(static_cast<double>(k));
  for (int j = 0; j < dy_; ++j) {
    double* col = a + (p + j) * k;
    for (int r = 0; r < k; ++r) col[r] = y_rows[r][j];
  }

  // Householder QR (LAPACK convention: H_c = I - tau_c u u^T with u = [1; a(c+1:K, c)]).
  for (int c = 0; c < p; ++c) {
    double* v = a + c * k;
    double sigma = 0.0;
    for (int r = c + 1; r < k; ++r) sigma += v[r] * v[r];
    const double x0 = v[c];
    const double norm = std::sqrt(x0 * x0 + sigma);
    if (!(norm > kRankTolerance * column_norm[c])) {
      failure_ = FitFailure::kCollinear;
      failed_column_ = c < kept ? input_of_column[c] : dx_;
      distinct_rows_ = CountDistinctRows(x_rows, dx_);
      return false;
    }
    const double beta = x0 >= 0.0 ? -norm : norm;
    tau[c] = (beta - x0) / beta;
    const double scale = 1.0 / (x0 - beta);
    for (int r = c + 1; r < k; ++r) v[r] *= scale;
    v[c] = beta;
    for (int d = c + 1; d < ncols; ++d) Reflect(c, a + d * k);
  }

  const double r_last = a[(p - 1) * k + (p - 1)];
  query_leverage_ = 1.0 / (r_last * r_last);
  double* prediction = Grow(&prediction_, dy_);
  double* rss = Grow(&rss_, dy_);
  for (int j = 0; j < dy_; ++j) {
    const double* qty = a + (p + j) * k;
    prediction[j] = qty[p - 1] / r_last;
    double sum = 0.0;
    for (int r = p; r < k; ++r) sum += qty[r] * qty[r];
    rss[j] = sum;
  }
  return true;
}

void LinearFit::Reflect(int c, double* z) const {
  const double* v = a_.data() + c * k_;
  double dot = z[c];
  for (int r = c + 1; r < k_; ++r) dot += v[r] * z[r];
  dot *= tau_[c];
  z[c] -= dot;
  for (int r = c + 1; r < k_; ++r) z[r] -= dot * v[r];
}

std::string LinearFit::Reason() const {
  switch (failure_) {
    case FitFailure::kNone:
      return "";
    case FitFailure::kTooFewRows:
      return absl::StrCat("too few neighbours: K = ", k_, " for p = ", p_,
                          " fitted columns (needs K >= p + 1 for a degree of freedom)");
    case FitFailure::kInputsConstant:
      return absl::StrCat("all ", k_, " neighbour inputs are identical: no slope can be fitted");
    case FitFailure::kCollinear:
      if (distinct_rows_ < p_) {
        return absl::StrCat("duplicate points: only ", distinct_rows_,
                            " distinct inputs among K = ", k_, " neighbours for p = ", p_,
                            " fitted columns");
      }
      if (failed_column_ == dx_) {
        // The bias comes last, so an affine dependency among the inputs shows up there.
        return absl::StrCat(
            "collinear neighbour inputs: an affine combination of the inputs is constant over the "
            "K = ",
            k_, " neighbours (relative tolerance ", kRankTolerance, ")");
      }
      return absl::StrCat("collinear neighbour inputs: input ", failed_column_,
                          " relative to the query is a linear combination of the inputs before "
                          "it (relative tolerance ",
                          kRankTolerance, ")");
  }
  return "";
}

std::vector<double> LinearFit::Beta() const {
  assert(failure_ == FitFailure::kNone);
  const int k = k_, p = p_;
  const double* a = a_.data();
  std::vector<double> beta((dx_ + 1) * dy_, 0.0);
  std::vector<double> b(p);
  for (int j = 0; j < dy_; ++j) {
    const double* qty = a + (p + j) * k;
    for (int c = p - 1; c >= 0; --c) {
      double sum = qty[c];
      for (int d = c + 1; d < p; ++d) sum -= a[d * k + c] * b[d];
      b[c] = sum / a[c * k + c];
    }
    // y = sum_i b_i (x_i - x_q,i) + b_bias, so the intercept absorbs -b_i x_q,i.
    double intercept = b[p - 1];
    for (int c = 0; c < p - 1; ++c) {
      const int i = input_of_column_[c];
      beta[i * dy_ + j] = b[c];
      intercept -= b[c] * x_q_[i];
    }
    beta[dx_ * dy_ + j] = intercept;
  }
  return beta;
}

void LinearFit::ComputeDiagnostics() {
  assert(failure_ == FitFailure::kNone);
  const int k = k_, p = p_;
  double* residuals = Grow(&residuals_, static_cast<size_t>(k) * dy_);
  double* leverages = Grow(&leverages_, k);
  double* z = Grow(&z_, k);
  // Residuals: Q [0; (Q^T Y)_{p:K}] = H_0 ... H_{p-1} applied last first.
  for (int j = 0; j < dy_; ++j) {
    const double* qty = a_.data() + (p + j) * k;
    std::fill(z, z + p, 0.0);
    std::copy(qty + p, qty + k, z + p);
    for (int c = p - 1; c >= 0; --c) Reflect(c, z);
    for (int r = 0; r < k; ++r) residuals[r * dy_ + j] = z[r];
  }
  // Leverages: squared row norms of the thin Q = Q [I_p; 0]; H_m leaves e_c alone for m > c.
  std::fill(leverages, leverages + k, 0.0);
  for (int c = 0; c < p; ++c) {
    std::fill(z, z + k, 0.0);
    z[c] = 1.0;
    for (int m = c; m >= 0; --m) Reflect(m, z);
    for (int r = 0; r < k; ++r) leverages[r] += z[r] * z[r];
  }
}

}  // namespace dynamem
