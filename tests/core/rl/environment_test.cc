#include "core/rl/environment.h"

#include <random>
#include <vector>

#include "core/sim/pendulum.h"
#include "core/sim/two_link_task.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(SimulatedEnvironmentTest, StepsTheDynamicsAndScoresWithTheTask) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  EXPECT_EQ(env.num_actions(), 3);
  std::mt19937_64 rng(1);
  EXPECT_EQ(env.Step(0).status().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(env.Reset(rng).ok());
  EXPECT_EQ(std::vector<double>(env.state().begin(), env.state().end()),
            (std::vector<double>{M_PI, 0.0}));
  std::vector<double> expected(2);
  ASSERT_TRUE(dynamics.Step(env.state(), task.action(2), absl::MakeSpan(expected)).ok());
  const std::vector<double> start(env.state().begin(), env.state().end());
  absl::StatusOr<StepOutcome> outcome = env.Step(2);
  ASSERT_TRUE(outcome.ok()) << outcome.status();
  EXPECT_EQ(std::vector<double>(env.state().begin(), env.state().end()), expected);
  EXPECT_EQ(outcome->reward, task.Reward(start, 2, expected));
  EXPECT_FALSE(outcome->ended());
  EXPECT_EQ(env.steps(), 1);
  EXPECT_EQ(env.Step(3).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(env.Step(-1).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(SimulatedEnvironmentTest, ReachingTheGoalOnTheLastStepIsTerminalNotTruncated) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  PendulumTaskOptions options;
  options.start_theta = 0.0;  // at rest in the goal: 0 V keeps it there
  options.max_steps = 1;
  const PendulumTask task = *PendulumTask::Create(options);
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  std::mt19937_64 rng(1);
  ASSERT_TRUE(env.Reset(rng).ok());
  absl::StatusOr<StepOutcome> outcome = env.Step(1);
  ASSERT_TRUE(outcome.ok());
  EXPECT_TRUE(outcome->terminal);
  EXPECT_FALSE(outcome->truncated);
  // Reset starts a new trial.
  ASSERT_TRUE(env.Reset(rng).ok());
  EXPECT_EQ(env.steps(), 0);
  EXPECT_TRUE(env.Step(1).ok());
}

TEST(SimulatedEnvironmentTest, DimensionsMustAgree) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const TwoLinkTask task = *TwoLinkTask::Create();
  EXPECT_EQ(SimulatedEnvironment::Create(dynamics, task).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(StateSpaceTest, ValidatesAndSamplesWithinBounds) {
  StateSpace space;
  space.lower = {-1.0, 0.0};
  space.upper = {1.0, 0.0};
  EXPECT_NE(space.Validate().message().find("lower[1]"), std::string::npos);
  space.upper = {1.0, 5.0};
  EXPECT_TRUE(space.Validate().ok());
  space.periodic = {true};
  EXPECT_NE(space.Validate().message().find("periodic"), std::string::npos);
  space.periodic = {};
  std::mt19937_64 rng(2);
  std::vector<double> x(2);
  double mean = 0.0;
  for (int i = 0; i < 10000; ++i) {
    SampleUniformState(space, rng, absl::MakeSpan(x));
    ASSERT_GE(x[0], -1.0);
    ASSERT_LT(x[0], 1.0);
    ASSERT_GE(x[1], 0.0);
    ASSERT_LT(x[1], 5.0);
    mean += x[1] / 10000;
  }
  EXPECT_NEAR(mean, 2.5, 0.06);  // 4 standard errors of the uniform mean
}

}  // namespace
}  // namespace dynamem
