#include "core/model/linear_fit.h"

#include <cmath>
#include <random>
#include <vector>

// GCC 12 reports -Wmaybe-uninitialized inside Eigen's AVX-512 GEMM kernels (a false positive of
// the intrinsics headers); the reference computations below use dynamic-size products.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "Eigen/Dense"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// A least-squares problem stored row by row, as the memory hands neighbours to the fit.
struct Problem {
  int dx = 0, dy = 0;
  std::vector<std::vector<double>> x, y;
  std::vector<double> x_q;

  std::vector<const double*> XRows() const {
    std::vector<const double*> rows;
    for (const auto& r : x) rows.push_back(r.data());
    return rows;
  }
  std::vector<const double*> YRows() const {
    std::vector<const double*> rows;
    for (const auto& r : y) rows.push_back(r.data());
    return rows;
  }
  bool Fit(LinearFit* fit) const { return fit->Compute(XRows(), YRows(), x_q, dy); }
};

// y = B^T x + c (+ noise), x uniform in [-1, 1]^dx, query uniform too.
Problem LinearProblem(int k, int dx, int dy, double noise, std::mt19937_64& rng, MatrixXd* b_out,
                      VectorXd* c_out) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> n(0.0, 1.0);
  MatrixXd b(dx, dy);
  VectorXd c(dy);
  for (int i = 0; i < dx; ++i)
    for (int j = 0; j < dy; ++j) b(i, j) = u(rng);
  for (int j = 0; j < dy; ++j) c(j) = u(rng);
  Problem p;
  p.dx = dx;
  p.dy = dy;
  for (int r = 0; r < k; ++r) {
    std::vector<double> x(dx), y(dy);
    for (double& v : x) v = u(rng);
    for (int j = 0; j < dy; ++j) {
      y[j] = c(j) + noise * n(rng);
      for (int i = 0; i < dx; ++i) y[j] += b(i, j) * x[i];
    }
    p.x.push_back(x);
    p.y.push_back(y);
  }
  p.x_q.resize(dx);
  for (double& v : p.x_q) v = u(rng);
  if (b_out != nullptr) *b_out = b;
  if (c_out != nullptr) *c_out = c;
  return p;
}

TEST(LinearFitTest, RecoversExactLinearFunction) {
  std::mt19937_64 rng(1);
  for (auto [k, dx, dy] : {std::tuple{5, 3, 3}, {10, 6, 4}, {40, 24, 18}, {7, 1, 1}}) {
    MatrixXd b;
    VectorXd c;
    const Problem p = LinearProblem(k, dx, dy, 0.0, rng, &b, &c);
    LinearFit fit;
    ASSERT_TRUE(p.Fit(&fit)) << fit.Reason();
    EXPECT_EQ(fit.columns(), dx + 1);
    EXPECT_EQ(fit.dof(), k - dx - 1);
    const std::vector<double> beta = fit.Beta();
    for (int j = 0; j < dy; ++j) {
      double truth = c(j);
      for (int i = 0; i < dx; ++i) {
        truth += b(i, j) * p.x_q[i];
        EXPECT_NEAR(beta[i * dy + j], b(i, j), 1e-10) << "k " << k << " i " << i << " j " << j;
      }
      EXPECT_NEAR(beta[dx * dy + j], c(j), 1e-10);
      EXPECT_NEAR(fit.prediction(j), truth, 1e-10);
      EXPECT_LT(fit.rss(j), 1e-20);
    }
  }
}

// The closed forms of Appendix A with an explicit (X^T X)^{-1}, as the reference. Besides the
// thesis' three shapes: 1 block of columns, 3 blocks (reflectors applied in pairs, p even) and 9
// blocks (several kernel panels plus a remainder, p odd).
TEST(LinearFitTest, MatchesClosedFormStatistics) {
  std::mt19937_64 rng(2);
  for (auto [k, dx, dy] :
       {std::tuple{5, 3, 3}, {10, 6, 4}, {40, 24, 18}, {6, 1, 2}, {30, 13, 10}, {90, 60, 5}}) {
    const Problem p = LinearProblem(k, dx, dy, 0.1, rng, nullptr, nullptr);
    MatrixXd x(k, dx + 1), y(k, dy);
    for (int r = 0; r < k; ++r) {
      for (int i = 0; i < dx; ++i) x(r, i) = p.x[r][i];
      x(r, dx) = 1.0;
      for (int j = 0; j < dy; ++j) y(r, j) = p.y[r][j];
    }
    VectorXd xq(dx + 1);
    for (int i = 0; i < dx; ++i) xq(i) = p.x_q[i];
    xq(dx) = 1.0;
    const MatrixXd inv = (x.transpose() * x).inverse();
    const MatrixXd beta = inv * x.transpose() * y;
    const MatrixXd resid = y - x * beta;
    const double h_q = xq.dot(inv * xq);

    LinearFit fit;
    ASSERT_TRUE(p.Fit(&fit)) << fit.Reason();
    fit.ComputeDiagnostics();
    EXPECT_NEAR(fit.query_leverage(), h_q, 1e-9 * (1.0 + h_q));
    const std::vector<double> b = fit.Beta();
    for (int j = 0; j < dy; ++j) {
      const double rss = resid.col(j).squaredNorm();
      EXPECT_NEAR(fit.rss(j), rss, 1e-9 * rss);
      EXPECT_NEAR(fit.s2(j), rss / (k - dx - 1), 1e-9 * rss);
      EXPECT_NEAR(fit.prediction(j), xq.dot(beta.col(j)), 1e-9);
      for (int i = 0; i <= dx; ++i) EXPECT_NEAR(b[i * dy + j], beta(i, j), 1e-8);
      for (int r = 0; r < k; ++r) EXPECT_NEAR(fit.residual(r, j), resid(r, j), 1e-9);
    }
    double trace = 0.0;
    for (int r = 0; r < k; ++r) {
      EXPECT_NEAR(fit.leverage(r), x.row(r).dot(inv * x.row(r).transpose()), 1e-9);
      trace += fit.leverage(r);
    }
    // The hat matrix is a projection onto p columns: its trace is p.
    EXPECT_NEAR(trace, dx + 1, 1e-9);
  }
}

// A discrete action shared by every neighbour: the column is dropped, the fit stays exact and
// dof = K - p counts only the fitted columns.
TEST(LinearFitTest, DropsConstantColumn) {
  std::mt19937_64 rng(3);
  MatrixXd b;
  VectorXd c;
  Problem p = LinearProblem(6, 3, 2, 0.0, rng, &b, &c);
  for (int r = 0; r < 6; ++r) {
    p.x[r][2] = 0.5;
    for (int j = 0; j < 2; ++j) {
      p.y[r][j] = c(j) + b(0, j) * p.x[r][0] + b(1, j) * p.x[r][1] + b(2, j) * 0.5;
    }
  }
  p.x_q[2] = -1.0;  // the query's own action differs: the answer ignores it
  LinearFit fit;
  ASSERT_TRUE(p.Fit(&fit)) << fit.Reason();
  EXPECT_FALSE(fit.input_used(2));
  EXPECT_TRUE(fit.input_used(0) && fit.input_used(1));
  EXPECT_EQ(fit.columns(), 3);
  EXPECT_EQ(fit.dof(), 3);
  const std::vector<double> beta = fit.Beta();
  for (int j = 0; j < 2; ++j) {
    EXPECT_NEAR(fit.prediction(j), c(j) + b(0, j) * p.x_q[0] + b(1, j) * p.x_q[1] + b(2, j) * 0.5,
                1e-10);
    EXPECT_EQ(beta[2 * 2 + j], 0.0);
    EXPECT_NEAR(beta[0 * 2 + j], b(0, j), 1e-10);
  }
  // h_q over the reduced columns [x0 x1 1].
  MatrixXd x(6, 3);
  for (int r = 0; r < 6; ++r) x.row(r) << p.x[r][0], p.x[r][1], 1.0;
  const Eigen::Vector3d xq(p.x_q[0], p.x_q[1], 1.0);
  EXPECT_NEAR(fit.query_leverage(), xq.dot((x.transpose() * x).inverse() * xq), 1e-10);
  // The diagnostics work on the reduced columns too: exact data leaves no residual.
  fit.ComputeDiagnostics();
  const MatrixXd inv = (x.transpose() * x).inverse();
  for (int r = 0; r < 6; ++r) {
    EXPECT_NEAR(fit.leverage(r), x.row(r).dot(inv * x.row(r).transpose()), 1e-10);
    for (int j = 0; j < 2; ++j) EXPECT_NEAR(fit.residual(r, j), 0.0, 1e-12);
  }
}

TEST(LinearFitTest, TooFewRows) {
  std::mt19937_64 rng(4);
  const Problem p = LinearProblem(4, 3, 1, 0.1, rng, nullptr, nullptr);
  LinearFit fit;
  EXPECT_FALSE(p.Fit(&fit));
  EXPECT_EQ(fit.failure(), FitFailure::kTooFewRows);
  EXPECT_NE(fit.Reason().find("too few neighbours: K = 4 for p = 4"), std::string::npos)
      << fit.Reason();
}

TEST(LinearFitTest, AllInputsIdentical) {
  std::mt19937_64 rng(5);
  Problem p = LinearProblem(6, 2, 1, 0.1, rng, nullptr, nullptr);
  for (auto& x : p.x) x = p.x[0];
  LinearFit fit;
  EXPECT_FALSE(p.Fit(&fit));
  EXPECT_EQ(fit.failure(), FitFailure::kInputsConstant);
  EXPECT_NE(fit.Reason().find("identical"), std::string::npos) << fit.Reason();
}

TEST(LinearFitTest, DuplicatePoints) {
  std::mt19937_64 rng(6);
  Problem p = LinearProblem(6, 3, 2, 0.1, rng, nullptr, nullptr);
  for (int r = 3; r < 6; ++r) p.x[r] = p.x[r - 3];  // 3 distinct points for p = 4 columns
  LinearFit fit;
  EXPECT_FALSE(p.Fit(&fit));
  EXPECT_EQ(fit.failure(), FitFailure::kCollinear);
  EXPECT_NE(fit.Reason().find("duplicate points: only 3 distinct inputs"), std::string::npos)
      << fit.Reason();
}

TEST(LinearFitTest, CollinearInputs) {
  std::mt19937_64 rng(7);
  Problem p = LinearProblem(8, 3, 1, 0.1, rng, nullptr, nullptr);
  LinearFit fit;
  // An affine dependency: caught at the bias column, which comes last.
  for (auto& x : p.x) x[1] = 2.0 * x[0] - 0.25;
  EXPECT_FALSE(p.Fit(&fit));
  EXPECT_EQ(fit.failure(), FitFailure::kCollinear);
  EXPECT_NE(fit.Reason().find("collinear neighbour inputs: an affine combination"),
            std::string::npos)
      << fit.Reason();
  // A linear dependency relative to the query: caught at the input itself.
  for (auto& x : p.x) x[1] = std::sin(7.0 * x[0]);
  for (auto& x : p.x) x[2] = p.x_q[2] + 0.5 * (x[0] - p.x_q[0]) - 3.0 * (x[1] - p.x_q[1]);
  EXPECT_FALSE(p.Fit(&fit));
  EXPECT_EQ(fit.failure(), FitFailure::kCollinear);
  EXPECT_NE(fit.Reason().find("collinear neighbour inputs: input 2"), std::string::npos)
      << fit.Reason();
}

// Far extrapolation is legitimate: finite, with a large leverage.
TEST(LinearFitTest, ExtrapolationStaysFinite) {
  std::mt19937_64 rng(8);
  Problem p = LinearProblem(10, 2, 1, 0.1, rng, nullptr, nullptr);
  p.x_q = {1e6, -1e6};
  LinearFit fit;
  ASSERT_TRUE(p.Fit(&fit)) << fit.Reason();
  EXPECT_TRUE(std::isfinite(fit.prediction(0)));
  EXPECT_GT(fit.query_leverage(), 1e9);
  EXPECT_TRUE(std::isfinite(fit.query_leverage()));
}

// Refitting reuses the buffers; a larger problem after a smaller one, or one with another row
// stride, must not see stale data in the fit or in the diagnostics.
TEST(LinearFitTest, ReusedAcrossSizes) {
  std::mt19937_64 rng(9);
  LinearFit fit;
  for (auto [k, dx, dy] : {std::tuple{40, 3, 2},
                           {5, 3, 2},
                           {12, 3, 2},
                           {40, 24, 18},
                           {5, 3, 2},
                           {90, 60, 5},
                           {10, 6, 4},
                           {40, 3, 2}}) {
    MatrixXd b;
    VectorXd c;
    const Problem p = LinearProblem(k, dx, dy, 0.0, rng, &b, &c);
    ASSERT_TRUE(p.Fit(&fit));
    fit.ComputeDiagnostics();
    double trace = 0.0;
    for (int r = 0; r < k; ++r) {
      trace += fit.leverage(r);
      for (int j = 0; j < dy; ++j) EXPECT_NEAR(fit.residual(r, j), 0.0, 1e-10);
    }
    EXPECT_NEAR(trace, dx + 1, 1e-9);
    for (int j = 0; j < dy; ++j) {
      double truth = c(j);
      for (int i = 0; i < dx; ++i) truth += b(i, j) * p.x_q[i];
      EXPECT_NEAR(fit.prediction(j), truth, 1e-10) << "k " << k << " dx " << dx;
    }
  }
}

// A copied fit reads its own buffers (they start at a 64-byte boundary found per buffer).
TEST(LinearFitTest, CopyKeepsResults) {
  std::mt19937_64 rng(10);
  const Problem p = LinearProblem(40, 24, 18, 0.1, rng, nullptr, nullptr);
  LinearFit fit;
  ASSERT_TRUE(p.Fit(&fit));
  fit.ComputeDiagnostics();
  const LinearFit copy = fit;
  EXPECT_EQ(copy.Beta(), fit.Beta());
  for (int r = 0; r < 40; ++r) {
    EXPECT_EQ(copy.leverage(r), fit.leverage(r));
    for (int j = 0; j < 18; ++j) EXPECT_EQ(copy.residual(r, j), fit.residual(r, j));
  }
}

}  // namespace
}  // namespace dynamem
