// The cart-pole against its invariants (with no force it conserves energy and horizontal
// momentum) and a fine-step reference; the mountain car against the book's equations stepped by
// hand and the energy-pumping policy that reaches the goal.
#include <cmath>
#include <random>
#include <vector>

#include "core/rl/environment.h"
#include "core/sim/cart_pole.h"
#include "core/sim/mountain_car.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(CartPoleTest, ConservesEnergyAndMomentumWithoutForce) {
  const CartPoleDynamics dynamics = *CartPoleDynamics::Create();
  std::vector<double> x = {0.0, 0.3, 0.5, -1.0}, next(4);
  const double energy = dynamics.Energy(x), momentum = dynamics.Momentum(x);
  for (int k = 0; k < 500; ++k) {  // 10 s, the pole swinging through the bottom
    ASSERT_TRUE(dynamics.Step(x, std::vector<double>{0.0}, absl::MakeSpan(next)).ok());
    x = next;
  }
  EXPECT_NEAR(dynamics.Energy(x), energy, 1e-6 * std::fabs(energy));
  EXPECT_NEAR(dynamics.Momentum(x), momentum, 1e-6);
}

TEST(CartPoleTest, MatchesAFineStepReference) {
  const CartPoleDynamics dynamics = *CartPoleDynamics::Create();
  CartPoleOptions fine_options;
  fine_options.substeps = 200;
  const CartPoleDynamics fine = *CartPoleDynamics::Create(fine_options);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (int i = 0; i < 100; ++i) {
    const std::vector<double> x = {u(rng), u(rng), u(rng), u(rng)};
    std::vector<double> a(4), b(4);
    ASSERT_TRUE(dynamics.Step(x, std::vector<double>{10.0}, absl::MakeSpan(a)).ok());
    ASSERT_TRUE(fine.Step(x, std::vector<double>{10.0}, absl::MakeSpan(b)).ok());
    for (int d = 0; d < 4; ++d) EXPECT_NEAR(a[d], b[d], 1e-7);  // RK4 error of one sample
  }
  // Pushing right accelerates the cart right and tips the upright pole left.
  double x_acc, theta_acc;
  dynamics.Accelerations(std::vector<double>{0, 0, 0, 0}, 10.0, &x_acc, &theta_acc);
  EXPECT_GT(x_acc, 0.0);
  EXPECT_LT(theta_acc, 0.0);
}

TEST(CartPoleTest, TaskFailsOutsideTheSafeBox) {
  const BoxTask task = *MakeCartPoleTask();
  EXPECT_EQ(task.state_dim(), 4);
  EXPECT_EQ(task.num_actions(), 2);
  EXPECT_FALSE(task.IsTerminal(std::vector<double>{2.4, 100.0, 0.2, -100.0}));
  EXPECT_TRUE(task.IsTerminal(std::vector<double>{2.41, 0, 0, 0}));
  EXPECT_TRUE(task.IsTerminal(std::vector<double>{0, 0, -0.21, 0}));
  EXPECT_EQ(task.Reward(std::vector<double>(4), 0, std::vector<double>(4)), 0.0);
  EXPECT_EQ(task.Reward(std::vector<double>(4), 0, std::vector<double>{3, 0, 0, 0}), -1.0);
  CartPoleTaskOptions bad;
  bad.force = 0.0;
  EXPECT_NE(MakeCartPoleTask(bad).status().message().find("force"), absl::string_view::npos);
}

TEST(MountainCarTest, TheBooksEquations) {
  const MountainCarDynamics dynamics;
  std::vector<double> next(2);
  ASSERT_TRUE(
      dynamics.Step(std::vector<double>{-0.5, 0.01}, std::vector<double>{1.0}, absl::MakeSpan(next))
          .ok());
  const double v = 0.01 + 0.001 - 0.0025 * std::cos(-1.5);
  EXPECT_DOUBLE_EQ(next[1], v);
  EXPECT_DOUBLE_EQ(next[0], -0.5 + v);
  // The left wall stops the car; the speed limit holds.
  ASSERT_TRUE(
      dynamics
          .Step(std::vector<double>{-1.19, -0.07}, std::vector<double>{-1.0}, absl::MakeSpan(next))
          .ok());
  EXPECT_EQ(next[0], kMountainCarMinPosition);
  EXPECT_EQ(next[1], 0.0);
}

TEST(MountainCarTest, PumpingEnergyReachesTheGoal) {
  const MountainCarDynamics dynamics;
  const BoxTask task = *MakeMountainCarTask();
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  std::mt19937_64 rng(1);
  int full_throttle_steps = 0;
  for (int trial = 0; trial < 20; ++trial) {
    ASSERT_TRUE(env.Reset(rng).ok());
    EXPECT_EQ(env.state()[1], 0.0);
    StepOutcome outcome;
    do {
      outcome = *env.Step(env.state()[1] < 0.0 ? 0 : 2);  // push along the velocity
      EXPECT_EQ(outcome.reward, -1.0);
    } while (!outcome.ended());
    EXPECT_TRUE(outcome.terminal);
    EXPECT_LT(env.steps(), 200);
    full_throttle_steps += env.steps();
  }
  // Always full throttle right never gets up.
  ASSERT_TRUE(env.Reset(rng).ok());
  StepOutcome outcome;
  do outcome = *env.Step(2);
  while (!outcome.ended());
  EXPECT_FALSE(outcome.terminal);
  EXPECT_GT(full_throttle_steps, 0);
}

}  // namespace
}  // namespace dynamem
