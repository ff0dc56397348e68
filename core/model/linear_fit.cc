#include "core/model/linear_fit.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>

#include "Eigen/Core"
#include "absl/strings/str_cat.h"

namespace dynamem {
namespace {

// A column block: 8 doubles, one 64-byte cache line (one AVX-512 or two AVX registers).
constexpr int kBlock = 8;
// Column blocks per pass of the reflector kernel, so that the partial products stay in registers.
constexpr int kMaxPanel = 4;
// The fit pairs reflectors only for trailing matrices at least this many blocks wide: pairing
// saves a pass over the panel but costs a strided update of one column first, which the
// pendulum (1 block) and two-link (2 blocks) shapes measured 10-15% slower with; the humanoid
// (6 blocks) gained 8%.
constexpr int kMinPairBlocks = 3;

// Grows `v` to at least n elements; never shrinks capacity, so a warm buffer does not allocate.
template <typename T>
T* Grow(std::vector<T>* v, size_t n) {
  if (v->size() < n) v->resize(n);
  return v->data();
}

// Grows `v` to hold n doubles from a 64-byte boundary and returns the index of that boundary:
// with rows a whole number of blocks, every block load and store then stays in one cache line.
// An index rather than a pointer, so that a copied LinearFit reads its own buffer.
size_t GrowAligned(std::vector<double>* v, size_t n) {
  Grow(v, n + kBlock - 1);
  const uintptr_t address = reinterpret_cast<uintptr_t>(v->data());
  return (-address % (kBlock * sizeof(double))) / sizeof(double);
}

int RoundUpToBlock(int n) { return (n + kBlock - 1) / kBlock * kBlock; }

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

// One column block as an Eigen fixed-size array: Eigen maps it onto whole SIMD registers on every
// target, where the compiler's own vectorizer turned some panel widths into scalar code.
using Lanes = Eigen::Array<double, kBlock, 1>;

// One or two Householder reflectors applied together, P <- H_2 H_1 P with H_i = I - tau_i v_i
// v_i^T. Both vectors span the panel's rows; the one that starts lower has zeros on top.
struct Reflectors {
  const double* v1;
  double tau1;
  const double* v2;  // nullptr: H_1 only
  double tau2;
  double v2_dot_v1;
};

// The rows x (B kBlock) panel at `a` (row stride `ld`) <- H_2 H_1 panel. With y_i = v_i^T P:
// w_1 = tau_1 y_1, w_2 = tau_2 v_2^T (P - v_1 w_1) = tau_2 (y_2 - (v_2^T v_1) w_1), and
// P <- P - v_1 w_1 - v_2 w_2 (the compact WY form of two reflectors). Both passes run along rows,
// so every operation is a full-width vector operation on B registers of partial products with
// no horizontal reduction, and a pair of reflectors reads and writes the panel once.
template <int B>
void ReflectPanel(const Reflectors& h, int rows, int ld, double* a) {
  Lanes y1[B], y2[B];
  for (int b = 0; b < B; ++b) {
    y1[b].setZero();
    y2[b].setZero();
  }
  if (h.v2 == nullptr) {
    // Even rows into y1 and odd rows into y2: two independent chains of additions per register.
    int r = 0;
    for (; r + 2 <= rows; r += 2) {
      const double v0 = h.v1[r], v1 = h.v1[r + 1];
      const double* row0 = a + static_cast<size_t>(r) * ld;
      const double* row1 = row0 + ld;
      for (int b = 0; b < B; ++b) {
        y1[b] += v0 * Eigen::Map<const Lanes>(row0 + b * kBlock);
        y2[b] += v1 * Eigen::Map<const Lanes>(row1 + b * kBlock);
      }
    }
    if (r < rows) {
      const double* row = a + static_cast<size_t>(r) * ld;
      for (int b = 0; b < B; ++b) y1[b] += h.v1[r] * Eigen::Map<const Lanes>(row + b * kBlock);
    }
    for (int b = 0; b < B; ++b) y1[b] = h.tau1 * (y1[b] + y2[b]);
    for (r = 0; r < rows; ++r) {
      const double vr = h.v1[r];
      double* row = a + static_cast<size_t>(r) * ld;
      for (int b = 0; b < B; ++b) Eigen::Map<Lanes>(row + b * kBlock) -= vr * y1[b];
    }
    return;
  }
  for (int r = 0; r < rows; ++r) {
    const double v1 = h.v1[r], v2 = h.v2[r];
    const double* row = a + static_cast<size_t>(r) * ld;
    for (int b = 0; b < B; ++b) {
      const Lanes x = Eigen::Map<const Lanes>(row + b * kBlock);
      y1[b] += v1 * x;
      y2[b] += v2 * x;
    }
  }
  for (int b = 0; b < B; ++b) {
    y1[b] *= h.tau1;
    y2[b] = h.tau2 * (y2[b] - h.v2_dot_v1 * y1[b]);
  }
  for (int r = 0; r < rows; ++r) {
    const double v1 = h.v1[r], v2 = h.v2[r];
    double* row = a + static_cast<size_t>(r) * ld;
    for (int b = 0; b < B; ++b) Eigen::Map<Lanes>(row + b * kBlock) -= v1 * y1[b] + v2 * y2[b];
  }
}

// sum_i x[i sx] y[i sy] for i < n, with four partial sums: the loads are independent, so the
// additions need not wait for each other.
double Dot(const double* x, size_t sx, const double* y, size_t sy, int n) {
  double part[4] = {0.0, 0.0, 0.0, 0.0};
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    for (int l = 0; l < 4; ++l) part[l] += x[(i + l) * sx] * y[(i + l) * sy];
  }
  for (; i < n; ++i) part[0] += x[i * sx] * y[i * sy];
  return (part[0] + part[1]) + (part[2] + part[3]);
}

// row = x - x_q, and folds it into the per-input minimum, maximum and sum of squares (`first`:
// start them). The buffers are distinct, which lets the loop vectorize across the inputs.
void CentreRow(const double* __restrict x, const double* __restrict x_q, int n, bool first,
               double* __restrict row, double* __restrict lo, double* __restrict hi,
               double* __restrict norm2) {
  if (first) {
    for (int i = 0; i < n; ++i) {
      const double d = x[i] - x_q[i];
      row[i] = d;
      lo[i] = d;
      hi[i] = d;
      norm2[i] = d * d;
    }
    return;
  }
  for (int i = 0; i < n; ++i) {
    const double d = x[i] - x_q[i];
    row[i] = d;
    lo[i] = std::min(lo[i], d);
    hi[i] = std::max(hi[i], d);
    norm2[i] += d * d;
  }
}

// Applies `h` to the rows x (blocks kBlock) matrix at `a` with row stride `ld`.
void Reflect(const Reflectors& h, int rows, int ld, int blocks, double* a) {
  for (; blocks >= kMaxPanel; blocks -= kMaxPanel, a += kMaxPanel * kBlock) {
    ReflectPanel<kMaxPanel>(h, rows, ld, a);
  }
  switch (blocks) {
    case 1:
      ReflectPanel<1>(h, rows, ld, a);
      break;
    case 2:
      ReflectPanel<2>(h, rows, ld, a);
      break;
    case 3:
      ReflectPanel<3>(h, rows, ld, a);
      break;
    default:
      break;
  }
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
  const int k = k_, dx = dx_, dy = dy_;
  std::copy(x_q.begin(), x_q.end(), Grow(&x_q_, dx));
  Grow(&column_of_input_, dx);
  Grow(&input_of_column_, dx);
  // The stride fits every column even when none is dropped, so it is known before the drop test.
  ld_ = RoundUpToBlock(dx + 1 + dy);
  a_offset_ = GrowAligned(&a_, static_cast<size_t>(k) * ld_);
  Grow(&lo_, dx);
  Grow(&hi_, dx);
  Grow(&column_norm_, dx + 1);
  if (k == 0) {
    failure_ = FitFailure::kTooFewRows;
    p_ = dx + 1;
    return false;
  }
  if (!CentreAndSelectInputs(x_rows)) return false;
  Augment(y_rows);
  if (!Factorize(x_rows)) return false;
  Solve();
  return true;
}

bool LinearFit::CentreAndSelectInputs(absl::Span<const double* const> x_rows) {
  const int k = k_, dx = dx_;
  double* a = a_.data() + a_offset_;
  double* lo = lo_.data();
  double* hi = hi_.data();
  double* norm2 = column_norm_.data();
  int* column_of_input = column_of_input_.data();
  int* input_of_column = input_of_column_.data();
  // Pass 1, row by row: X - x_q into the first dx columns, with each input's range and squared
  // norm.
  for (int r = 0; r < k; ++r) {
    CentreRow(x_rows[r], x_q_.data(), dx, r == 0, a + static_cast<size_t>(r) * ld_, lo, hi, norm2);
  }
  // Keep the inputs that vary over the rows.
  int kept = 0;
  for (int i = 0; i < dx; ++i) {
    const bool constant =
        hi[i] - lo[i] <= kRankTolerance * std::max(std::fabs(lo[i]), std::fabs(hi[i]));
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
  return true;
}

void LinearFit::Augment(absl::Span<const double* const> y_rows) {
  // Pass 2: the row-major augmented matrix [X - x_q (kept columns), 1 | Y | 0 padding] with the
  // row length a whole number of blocks.
  const int k = k_, dx = dx_, dy = dy_, p = p_, kept = p_ - 1;
  const int ncols = p + dy;
  const int blocks = RoundUpToBlock(ncols) / kBlock;
  double* a = a_.data() + a_offset_;
  const int* input_of_column = input_of_column_.data();
  double* norm2 = column_norm_.data();
  double* column_norm = norm2;  // compacted in place: input_of_column[c] >= c
  for (int c = 0; c < kept; ++c) column_norm[c] = std::sqrt(norm2[input_of_column[c]]);
  column_norm[kept] = std::sqrt(static_cast<double>(k));
  for (int r = 0; r < k; ++r) {
    double* row = a + static_cast<size_t>(r) * ld_;
    if (kept < dx) {
      for (int c = 0; c < kept; ++c) row[c] = row[input_of_column[c]];
    }
    row[kept] = 1.0;
    std::copy(y_rows[r], y_rows[r] + dy, row + p);
    std::fill(row + ncols, row + blocks * kBlock, 0.0);
  }
}

bool LinearFit::MakeReflector(int c, const double* x, size_t s, int n,
                              absl::Span<const double* const> x_rows, double* beta) {
  const double x0 = x[0];
  const double norm = std::sqrt(x0 * x0 + Dot(x + s, s, x + s, s, n - 1));
  if (!(norm > kRankTolerance * column_norm_[c])) {
    failure_ = FitFailure::kCollinear;
    failed_column_ = c < p_ - 1 ? input_of_column_[c] : dx_;
    distinct_rows_ = CountDistinctRows(x_rows, dx_);
    return false;
  }
  *beta = x0 >= 0.0 ? -norm : norm;
  tau_[c] = (*beta - x0) / *beta;
  const double scale = 1.0 / (x0 - *beta);
  double* v = v_.data() + static_cast<size_t>(c) * k_ + c;
  if (c > 0) v[-1] = 0.0;  // so that v_c also spans row c - 1, for pairs
  v[0] = 1.0;
  for (int r = 1; r < n; ++r) v[r] = x[r * s] * scale;
  return true;
}

bool LinearFit::Factorize(absl::Span<const double* const> x_rows) {
  // Householder QR (LAPACK convention: H_c = I - tau_c v_c v_c^T, with v_c 1 in row c and the
  // scaled part of column c below it). The reflectors are kept apart in v_ and R's sub-diagonal
  // is stored as exact zeros, so reflectors can be applied to whole blocks: columns before c are
  // zero in rows c..K-1 and come out unchanged, and the columns being reduced are overwritten
  // with their exact R part afterwards. On wide matrices the reflectors of columns c and c + 1
  // go together: H_c is first applied to column c + 1 alone to form v_{c+1}, then both to the
  // trailing blocks in one pass.
  const int k = k_, p = p_;
  const int blocks = RoundUpToBlock(p + dy_) / kBlock;
  double* a = a_.data() + a_offset_;
  double* tau = Grow(&tau_, p);
  double* vs = Grow(&v_, static_cast<size_t>(p) * k);
  double* next = Grow(&next_column_, k);
  const size_t ld = ld_;
  for (int c = 0; c < p;) {
    const int rows = k - c;
    double* corner = a + c * ld + c;  // A(c, c)
    double beta1 = 0.0, beta2 = 0.0;
    if (!MakeReflector(c, corner, ld, rows, x_rows, &beta1)) return false;
    const double* v1 = vs + static_cast<size_t>(c) * k + c;
    Reflectors h{v1, tau[c], nullptr, 0.0, 0.0};
    const bool pair = c + 1 < p && blocks - (c + 2) / kBlock >= kMinPairBlocks;
    if (pair) {
      // Column c + 1 after H_c, rows c..K-1.
      const double t = tau[c] * Dot(v1, 1, corner + 1, ld, rows);
      for (int r = 0; r < rows; ++r) next[r] = corner[r * ld + 1] - t * v1[r];
      if (!MakeReflector(c + 1, next + 1, 1, rows - 1, x_rows, &beta2)) return false;
      h.v2 = v1 + k;  // v_{c+1} from row c, where it is 0
      h.tau2 = tau[c + 1];
      h.v2_dot_v1 = Dot(h.v2 + 1, 1, v1 + 1, 1, rows - 1);
    }
    const int first = (c + (pair ? 2 : 1)) / kBlock;
    Reflect(h, rows, ld_, blocks - first, a + c * ld + first * kBlock);
    corner[0] = beta1;
    for (int r = 1; r < rows; ++r) corner[r * ld] = 0.0;
    if (pair) {
      corner[1] = next[0];
      corner[ld + 1] = beta2;
      for (int r = 2; r < rows; ++r) corner[r * ld + 1] = 0.0;
    }
    c += pair ? 2 : 1;
  }
  return true;
}

void LinearFit::Solve() {
  const int k = k_, p = p_, dy = dy_;
  const double* a = a_.data() + a_offset_;
  const double* r_last_row = a + static_cast<size_t>(p - 1) * ld_;
  const double r_last = r_last_row[p - 1];
  query_leverage_ = 1.0 / (r_last * r_last);
  double* prediction = Grow(&prediction_, dy);
  double* rss = Grow(&rss_, dy);
  for (int j = 0; j < dy; ++j) {
    prediction[j] = r_last_row[p + j] / r_last;
    rss[j] = 0.0;
  }
  // RSS_j = ||(Q^T Y)_{p:K, j}||^2, accumulated row by row (vectorizes across the outputs).
  for (int r = p; r < k; ++r) {
    const double* qty = a + static_cast<size_t>(r) * ld_ + p;
    for (int j = 0; j < dy; ++j) rss[j] += qty[j] * qty[j];
  }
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
  const int p = p_;
  const double* a = a_.data() + a_offset_;
  auto at = [&](int r, int c) { return a[static_cast<size_t>(r) * ld_ + c]; };
  std::vector<double> beta((dx_ + 1) * dy_, 0.0);
  std::vector<double> b(p);
  for (int j = 0; j < dy_; ++j) {
    for (int c = p - 1; c >= 0; --c) {
      double sum = at(c, p + j);
      for (int d = c + 1; d < p; ++d) sum -= at(c, d) * b[d];
      b[c] = sum / at(c, c);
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
  const int k = k_, p = p_, dy = dy_;
  const int ncols = p + dy;
  const int blocks = RoundUpToBlock(ncols) / kBlock;
  z_offset_ = GrowAligned(&z_, static_cast<size_t>(k) * ld_);
  double* z = z_.data() + z_offset_;
  double* leverages = Grow(&leverages_, k);
  // Z = Q [I_p 0; 0 (Q^T Y)_{p:K}]: its first p columns are the thin Q, whose squared row norms
  // are the leverages, and its last d_y columns are the residuals Q [0; (Q^T Y)_{p:K}]. One
  // backward sweep H_{p-1}, ..., H_0 with the fit's own kernel; H_m leaves the columns before m
  // alone (they are e_c with c < m), so it starts at the block holding column m.
  for (int r = 0; r < k; ++r) {
    double* row = z + static_cast<size_t>(r) * ld_;
    std::fill(row, row + blocks * kBlock, 0.0);
    if (r < p) {
      row[r] = 1.0;
    } else {
      const double* qty = a_.data() + a_offset_ + static_cast<size_t>(r) * ld_ + p;
      std::copy(qty, qty + dy, row + p);
    }
  }
  // Pairs (m - 1, m) from the last reflector down, H_m applied first.
  for (int m = p - 1; m >= 0; m -= 2) {
    const int top = m > 0 ? m - 1 : 0;
    const double* vm = v_.data() + static_cast<size_t>(m) * k + top;
    Reflectors h{vm, tau_[m], nullptr, 0.0, 0.0};
    if (m > 0) {
      h.v2 = vm - k;  // v_{m-1} from row m - 1
      h.tau2 = tau_[m - 1];
      h.v2_dot_v1 = Dot(h.v2 + 1, 1, vm + 1, 1, k - m);
    }
    const int first = top / kBlock;
    Reflect(h, k - top, ld_, blocks - first, z + static_cast<size_t>(top) * ld_ + first * kBlock);
  }
  for (int r = 0; r < k; ++r) {
    const double* row = z + static_cast<size_t>(r) * ld_;
    double h = 0.0;
    for (int c = 0; c < p; ++c) h += row[c] * row[c];
    leverages[r] = h;
  }
}

}  // namespace dynamem
