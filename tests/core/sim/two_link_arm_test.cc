#include "core/sim/two_link_arm.h"

#include <cmath>
#include <random>

#include "Eigen/LU"
#include "core/memory/metric.h"
#include "core/sim/integrator.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

TwoLinkArm MakeArm(const TwoLinkArmOptions& options = {}) {
  absl::StatusOr<TwoLinkArm> arm = TwoLinkArm::Create(options);
  EXPECT_TRUE(arm.ok()) << arm.status();
  return *arm;
}

TwoLinkArmOptions Undamped(int substeps) {
  TwoLinkArmOptions options;
  options.params.b1 = 0.0;
  options.params.b2 = 0.0;
  options.substeps = substeps;
  return options;
}

// Largest |E(t) - E(0)| over 10 s of free motion from a state that swings through the upright.
double EnergyDrift(const TwoLinkArm& arm) {
  TwoLinkArm::State x(2.5, -1.0, 1.5, -2.0);
  const double e0 = arm.Energy(x);
  double drift = 0.0;
  for (int t = 0; t < 200; ++t) {
    x = arm.Step(x, TwoLinkArm::Input::Zero());
    drift = std::max(drift, std::fabs(arm.Energy(x) - e0));
  }
  return drift;
}

TEST(TwoLinkArmTest, UndampedFreeMotionConservesEnergy) {
  const TwoLinkArm arm = MakeArm(Undamped(10));
  // The swing exchanges several joules between kinetic and potential energy...
  EXPECT_LT(EnergyDrift(arm), 1e-5);
  // ...and what drift there is, is RK4's: it shrinks about 2^4-fold when the step is halved.
  const double coarse = EnergyDrift(MakeArm(Undamped(5)));
  EXPECT_GT(coarse / EnergyDrift(arm), 8.0);
}

TEST(TwoLinkArmTest, PowerBalanceHoldsAtRandomStates) {
  // dE/dt = w^T u - b1 w1^2 - b2 w2^2: input power minus damping losses, for the real (damped)
  // arm. dE/dt is taken by central differences of Energy along Derivative.
  const TwoLinkArm arm = MakeArm();
  const TwoLinkArmParams& p = arm.options().params;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), speed(-6.0, 6.0), volt(-1.5, 1.5);
  for (int i = 0; i < 100; ++i) {
    const TwoLinkArm::State x(angle(rng), angle(rng), speed(rng), speed(rng));
    const TwoLinkArm::Input u(volt(rng), volt(rng));
    const TwoLinkArm::State dx = arm.Derivative(x, u);
    const double h = 1e-6;
    const double de_dt = (arm.Energy(x + h * dx) - arm.Energy(x - h * dx)) / (2 * h);
    const double power = x[2] * u[0] + x[3] * u[1] - p.b1 * x[2] * x[2] - p.b2 * x[3] * x[3];
    EXPECT_NEAR(de_dt, power, 1e-6 * (1 + std::fabs(power))) << "state " << x.transpose();
  }
}

TEST(TwoLinkArmTest, DampingDissipatesEnergy) {
  const TwoLinkArm arm = MakeArm();
  TwoLinkArm::State x(2.5, -1.0, 1.5, -2.0);
  const double e0 = arm.Energy(x);
  for (int t = 0; t < 400; ++t) x = arm.Step(x, TwoLinkArm::Input::Zero());
  EXPECT_LT(arm.Energy(x), e0 - 0.1);
}

TEST(TwoLinkArmTest, MassMatrixIsSymmetricPositiveDefinite) {
  const TwoLinkArm arm = MakeArm();
  for (double theta2 = -M_PI; theta2 < M_PI; theta2 += 0.1) {
    const Eigen::Matrix2d m = arm.MassMatrix(Eigen::Vector2d(0.3, theta2));
    EXPECT_EQ(m(0, 1), m(1, 0));
    // The smaller eigenvalue of a symmetric 2x2 matrix, in closed form.
    const double tr = m.trace(), det = m.determinant();
    const double min_eig = 0.5 * (tr - std::sqrt(tr * tr - 4.0 * det));
    EXPECT_GT(min_eig, 1e-3) << "theta2 = " << theta2;
  }
}

TEST(TwoLinkArmTest, EquilibriaStayPut) {
  const TwoLinkArm arm = MakeArm();
  // Hanging down (stable) and upright (unstable but exact: G = 0, no motion to amplify).
  for (const TwoLinkArm::State& rest :
       {TwoLinkArm::State(-M_PI, 0.0, 0.0, 0.0), TwoLinkArm::State(0.0, 0.0, 0.0, 0.0)}) {
    TwoLinkArm::State x = rest;
    for (int t = 0; t < 100; ++t) x = arm.Step(x, TwoLinkArm::Input::Zero());
    for (int i = 0; i < 2; ++i) EXPECT_NEAR(AxisDistance(x[i], rest[i], 2 * M_PI), 0.0, 1e-9);
    EXPECT_NEAR(x.tail<2>().norm(), 0.0, 1e-9);
  }
  // Any posture is an equilibrium when the input cancels gravity (unclipped Derivative).
  const Eigen::Vector2d theta(0.7, -1.2);
  TwoLinkArm::State x;
  x << theta, 0.0, 0.0;
  EXPECT_NEAR(arm.Derivative(x, arm.Gravity(theta)).norm(), 0.0, 1e-12);
  // Without that input, gravity pulls the arm away from upright, towards hanging.
  EXPECT_GT(arm.Derivative(TwoLinkArm::State(0.1, 0.0, 0.0, 0.0), TwoLinkArm::Input::Zero())[2],
            0.0);
}

TEST(TwoLinkArmTest, InputsAreClippedToTheLimits) {
  const TwoLinkArm arm = MakeArm();
  const TwoLinkArm::State x(0.5, 0.2, 0.0, 0.0);
  EXPECT_EQ(arm.Step(x, TwoLinkArm::Input(10.0, -10.0)), arm.Step(x, TwoLinkArm::Input(1.5, -1.0)));
  EXPECT_NE(arm.Step(x, TwoLinkArm::Input(1.0, -0.5)), arm.Step(x, TwoLinkArm::Input(1.5, -1.0)));
}

TEST(TwoLinkArmTest, WrapAngleMapsToHalfOpenInterval) {
  EXPECT_DOUBLE_EQ(WrapAngle(0.0), 0.0);
  EXPECT_DOUBLE_EQ(WrapAngle(M_PI), -M_PI);
  EXPECT_DOUBLE_EQ(WrapAngle(-M_PI), -M_PI);
  EXPECT_NEAR(WrapAngle(3 * M_PI + 0.25), -M_PI + 0.25, 1e-12);
  EXPECT_NEAR(WrapAngle(-2 * M_PI - 0.5), -0.5, 1e-12);
  EXPECT_NEAR(WrapAngle(100.0), 100.0 - 32 * M_PI, 1e-12);
  EXPECT_GE(WrapAngle(-1e-17), -M_PI);
  EXPECT_LT(WrapAngle(-1e-17), M_PI);
}

TEST(TwoLinkArmTest, StepWrapsAnglesOfASpinningArm) {
  // A fast spin crosses the seam; the wrapped state equals the unwrapped integration modulo 2 pi.
  const TwoLinkArm arm = MakeArm();
  TwoLinkArm::State x(3.0, -3.0, 15.0, -15.0), unwrapped = x;
  const auto f = [&arm](const TwoLinkArm::State& s, const TwoLinkArm::Input& u) {
    return arm.Derivative(s, u);
  };
  for (int t = 0; t < 20; ++t) {
    x = arm.Step(x, TwoLinkArm::Input::Zero());
    unwrapped = Rk4Integrate(f, unwrapped, TwoLinkArm::Input::Zero().eval(), 0.05, 10);
    for (int i = 0; i < 2; ++i) {
      EXPECT_GE(x[i], -M_PI);
      EXPECT_LT(x[i], M_PI);
      EXPECT_NEAR(AxisDistance(x[i], unwrapped[i], 2 * M_PI), 0.0, 1e-9);
    }
  }
  EXPECT_GT(std::fabs(unwrapped[0]), M_PI);  // the test did cross the seam
}

TEST(TwoLinkArmTest, RejectsBadOptions) {
  TwoLinkArmOptions options;
  options.sample_time = 0.0;
  EXPECT_EQ(TwoLinkArm::Create(options).status().message(),
            "TwoLinkArmOptions.sample_time must be finite and > 0, got 0");
  options = {};
  options.substeps = 0;
  EXPECT_FALSE(TwoLinkArm::Create(options).ok());
  options = {};
  options.params.b1 = -1;
  EXPECT_FALSE(TwoLinkArm::Create(options).ok());
}

}  // namespace
}  // namespace dynamem
