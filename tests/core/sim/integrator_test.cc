#include "core/sim/integrator.h"

#include <cmath>

#include "Eigen/Core"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

// x' = A x + B u with A = [0 1; -1 0] (harmonic oscillator) and a constant input on the velocity:
// x1'' = -x1 + u, so x1(t) = u + (x1(0) - u) cos t + x2(0) sin t.
Eigen::Vector2d Oscillator(const Eigen::Vector2d& x, double u) {
  return Eigen::Vector2d(x[1], -x[0] + u);
}

Eigen::Vector2d Exact(const Eigen::Vector2d& x0, double u, double t) {
  const double a = x0[0] - u;
  return Eigen::Vector2d(u + a * std::cos(t) + x0[1] * std::sin(t),
                         -a * std::sin(t) + x0[1] * std::cos(t));
}

double ErrorWithSteps(int steps) {
  const Eigen::Vector2d x0(1.0, -0.5);
  const double u = 0.3, t = 2.0;
  const Eigen::Vector2d x = Rk4Integrate(Oscillator, x0, u, t, steps);
  return (x - Exact(x0, u, t)).norm();
}

TEST(Rk4Test, MatchesClosedFormSolution) { EXPECT_LT(ErrorWithSteps(200), 1e-9); }

TEST(Rk4Test, GlobalErrorIsFourthOrder) {
  // Halving the step divides the global error by 2^4 for a fourth-order method.
  for (int steps : {10, 20, 40}) {
    const double ratio = ErrorWithSteps(steps) / ErrorWithSteps(2 * steps);
    EXPECT_NEAR(ratio, 16.0, 1.5) << "steps = " << steps;
  }
}

TEST(Rk4Test, OneStepOfLinearScalarOdeIsTheTaylorPolynomial) {
  // For x' = lambda x, one RK4 step multiplies by 1 + z + z^2/2 + z^3/6 + z^4/24, z = lambda h.
  const double lambda = -1.7, h = 0.3, z = lambda * h;
  const auto f = [lambda](const Eigen::Matrix<double, 1, 1>& x, double) {
    return Eigen::Matrix<double, 1, 1>(lambda * x[0]);
  };
  const Eigen::Matrix<double, 1, 1> x = Rk4Step(f, Eigen::Matrix<double, 1, 1>(2.0), 0.0, h);
  EXPECT_NEAR(x[0], 2.0 * (1 + z + z * z / 2 + z * z * z / 6 + z * z * z * z / 24), 1e-15);
}

}  // namespace
}  // namespace dynamem
