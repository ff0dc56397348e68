// LinearFit: the least-squares core of LLR (thesis Section 3-3-2, Appendix A). Fits K output rows
// y_i (d_y values) on [x_i 1] (d_x + 1 columns) and gives what prediction intervals and PRESS need.
// A LinearFit owns reusable buffers that only grow, so refitting same-sized problems allocates
// nothing. Thread safety: thread-compatible; use one LinearFit per thread (LlrModel keeps one in
// thread-local storage).
//
// Method. Inputs are taken relative to the query point x_q and the bias column comes last; the
// augmented matrix [X - x_q, 1 | Y] is reduced by Householder QR. QR rather than Cholesky of the
// Gram matrix X^T X because the Gram matrix squares the condition number: a relative rank test on
// R's diagonal then resolves near-collinearity only down to sqrt(machine eps) and exact linear data
// is recovered to ~cond^2 eps instead of ~cond eps. Carrying Y through the same reflections gives
// Q^T Y, whose bottom K - p rows hold the residual sums of squares without forming residuals. With
// the query at the origin and the bias last, the fitted value at x_q is the intercept
// (Q^T Y)_{p-1} / R_{p-1,p-1} and h_q = x_q^T (X^T X)^{-1} x_q = 1 / R_{p-1,p-1}^2, so a
// prediction needs no back-substitution at all; centring at the query also conditions the bias
// column far better than raw coordinates do.
//
// Layout and speed. The matrix is row-major with rows padded to whole 64-byte blocks of 8
// doubles, and a reflector is applied to all trailing columns at once (w = tau v^T A, then
// A -= v w) on a few blocks held in SIMD registers: column-major per-column dot products are
// serial reductions the compiler does not vectorize without -ffast-math, this form has none. On
// matrices 3 or more blocks wide (the humanoid shape) reflectors are applied in pairs in compact
// WY form, which halves the passes over the matrix. The PRESS diagnostics use the same kernel.
// Every step is still Householder QR arithmetic (no normal equations), so the accuracy above
// holds; only the rounding order differs from a textbook column-by-column loop.
//
// Degeneracy. An input column that is constant over the K rows (e.g. a discrete action that all
// neighbours share) is collinear with the bias; it is dropped, the prediction then does not depend
// on that input (its coefficient is reported as 0), and p counts the fitted columns only:
// dof = K - p. What remains degenerate is a failure with a reason, never NaN: every input constant,
// K < p + 1, or a column whose part orthogonal to the earlier columns is below kRankTolerance
// times its norm (duplicate points, collinear inputs).
#ifndef DYNAMEM_CORE_MODEL_LINEAR_FIT_H_
#define DYNAMEM_CORE_MODEL_LINEAR_FIT_H_

#include <cstddef>
#include <string>
#include <vector>

#include "absl/types/span.h"

namespace dynamem {

enum class FitFailure {
  kNone,
  kTooFewRows,      // K < p + 1: no degree of freedom left for the noise estimate
  kInputsConstant,  // every input column is constant over the rows: no slope can be fitted
  kCollinear,       // rank deficient after dropping constant columns
};

class LinearFit {
 public:
  // Relative tolerance of the rank test on R's diagonal, and of the constant-column test (spread
  // over the rows relative to the largest magnitude in the column).
  static constexpr double kRankTolerance = 1e-9;

  // Fits y_rows[i] (output_dim values) on x_rows[i] (x_q.size() values) for the K =
  // x_rows.size() rows. Returns true when the fit exists; otherwise failure() and Reason() say
  // why and the accessors below are not valid. Preconditions: y_rows.size() == x_rows.size(),
  // output_dim >= 1, finite values.
  bool Compute(absl::Span<const double* const> x_rows, absl::Span<const double* const> y_rows,
               absl::Span<const double> x_q, int output_dim);

  FitFailure failure() const { return failure_; }
  // A sentence naming the degeneracy and the numbers involved; empty after a successful fit.
  std::string Reason() const;

  // Valid after a successful Compute.
  int rows() const { return k_; }
  int input_dim() const { return dx_; }
  int output_dim() const { return dy_; }
  // p: the fitted columns, the bias included.
  int columns() const { return p_; }
  int dof() const { return k_ - p_; }
  // False for an input dropped as constant over the rows.
  bool input_used(int i) const { return column_of_input_[i] >= 0; }
  // The fitted value at x_q of output j.
  double prediction(int j) const { return prediction_[j]; }
  // RSS_j and s_j^2 = RSS_j / (K - p).
  double rss(int j) const { return rss_[j]; }
  double s2(int j) const { return rss_[j] / dof(); }
  // h_q = x_q^T (X^T X)^{-1} x_q over the fitted columns.
  double query_leverage() const { return query_leverage_; }

  // The coefficients in the original coordinates, (input_dim + 1) x output_dim row-major: row i
  // is input i's slope (0 when dropped), the last row the intercept. Allocates; not for hot paths.
  std::vector<double> Beta() const;

  // Computes the residuals e_ij = y_ij - yhat_ij and the leverages h_i = x_i^T (X^T X)^{-1} x_i
  // (for PRESS) in one backward sweep of the reflectors over [I_p 0; 0 (Q^T Y)_{p:K}], which
  // yields the thin Q (h_i is the squared norm of its row i) and the residuals together; costs
  // about as much as Compute.
  void ComputeDiagnostics();
  // Valid after ComputeDiagnostics.
  double residual(int i, int j) const {
    return z_[z_offset_ + static_cast<size_t>(i) * ld_ + p_ + j];
  }
  double leverage(int i) const { return leverages_[i]; }

 private:
  // Compute's steps, in order; the two that can fail set failure_ and return false.
  // X - x_q into a_, each input's range and norm, and the inputs kept (those that vary).
  bool CentreAndSelectInputs(absl::Span<const double* const> x_rows);
  // The augmented matrix [X - x_q (kept columns), 1 | Y | padding] and the columns' norms.
  void Augment(absl::Span<const double* const> y_rows);
  // Householder QR of the augmented matrix in place.
  bool Factorize(absl::Span<const double* const> x_rows);
  // Reflector c (v_c, tau_c) from x (n values, stride s, from row c); false for a rank
  // deficiency, diagnosed over x_rows.
  bool MakeReflector(int c, const double* x, size_t s, int n,
                     absl::Span<const double* const> x_rows, double* beta);
  // The prediction, the query's leverage and the RSS from R and Q^T Y.
  void Solve();

  FitFailure failure_ = FitFailure::kNone;
  int k_ = 0, dx_ = 0, dy_ = 0, p_ = 0;
  // Row stride of a_ and z_: d_x + 1 + d_y rounded up to a multiple of 8.
  int ld_ = 0;
  // Where the 64-byte aligned matrices start in a_ and z_.
  size_t a_offset_ = 0, z_offset_ = 0;
  int failed_column_ = -1;  // for kCollinear: the input index, or dx_ for the bias column
  int distinct_rows_ = 0;   // for kCollinear: distinct input rows among the K
  double query_leverage_ = 0.0;
  std::vector<int> column_of_input_;  // fitted column of each input, -1 when dropped
  std::vector<int> input_of_column_;  // inverse map for the fitted input columns
  std::vector<double> x_q_;
  std::vector<double> a_;  // row-major K x ld_: R (zeros below the diagonal) | Q^T Y | padding
  // Reflector c in v_[c K + c - 1, c K + K): 0 (for c > 0), 1, then the scaled column.
  std::vector<double> v_;
  std::vector<double> next_column_;  // column c + 1 after H_c, while pairing reflectors
  std::vector<double> tau_, column_norm_, lo_, hi_;
  std::vector<double> prediction_, rss_;
  std::vector<double> z_;  // row-major K x ld_: thin Q | residuals, after ComputeDiagnostics
  std::vector<double> leverages_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MODEL_LINEAR_FIT_H_
