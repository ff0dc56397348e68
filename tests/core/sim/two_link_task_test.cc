#include "core/sim/two_link_task.h"

#include <cmath>
#include <random>
#include <vector>

#include "core/rl/environment.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

TwoLinkDynamics MakeDynamics(const TwoLinkDynamicsOptions& options = {}) {
  absl::StatusOr<TwoLinkDynamics> dynamics = TwoLinkDynamics::Create(options);
  EXPECT_TRUE(dynamics.ok()) << dynamics.status();
  return *dynamics;
}

TwoLinkTask MakeTask(const TwoLinkTaskOptions& options = {}) {
  absl::StatusOr<TwoLinkTask> task = TwoLinkTask::Create(options);
  EXPECT_TRUE(task.ok()) << task.status();
  return *task;
}

TEST(TwoLinkTaskTest, ActionSetIsTheProductOfTorqueLevels) {
  const TwoLinkTask task = MakeTask();
  ASSERT_EQ(task.num_actions(), 9);
  ASSERT_EQ(task.action_dim(), 2);
  EXPECT_EQ(task.action(0)[0], -1.5);
  EXPECT_EQ(task.action(0)[1], -1.0);
  EXPECT_EQ(task.action(5)[0], 0.0);  // 3 * 1 + 2
  EXPECT_EQ(task.action(5)[1], 1.0);
  EXPECT_EQ(task.action(8)[0], 1.5);
  EXPECT_EQ(task.action(8)[1], 1.0);
  EXPECT_EQ(task.state_dim(), 4);
  EXPECT_EQ(task.max_steps(), 200);
}

TEST(TwoLinkTaskTest, BoxRewardAndGoal) {
  const TwoLinkTask task = MakeTask();
  const std::vector<double> away = {M_PI, 0.0, 0.0, 0.0};
  const std::vector<double> goal = {0.1, -0.1, 0.2, -0.2};
  EXPECT_EQ(task.Reward(away, 4, goal), 10.0);
  EXPECT_EQ(task.Reward(goal, 4, away), -1.0);
  EXPECT_TRUE(task.IsTerminal(goal));
  EXPECT_FALSE(task.IsTerminal(away));
  EXPECT_FALSE(task.IsTerminal(std::vector<double>{0.0, 0.0, 0.0, 0.3}));   // |omega2| = 0.3
  EXPECT_FALSE(task.IsTerminal(std::vector<double>{0.0, 0.18, 0.0, 0.0}));  // > 10 deg
  TwoLinkTaskOptions options;
  options.goal_is_terminal = false;
  const TwoLinkTask continuing = MakeTask(options);
  EXPECT_FALSE(continuing.IsTerminal(goal));
  EXPECT_EQ(continuing.Reward(away, 4, goal), 10.0);
}

TEST(TwoLinkDynamicsTest, StepIsTheArmsStepWithClippedVelocities) {
  const TwoLinkDynamics dynamics = MakeDynamics();
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), velocity(-2.0, 2.0), u(-2.0, 2.0);
  for (int i = 0; i < 200; ++i) {
    const TwoLinkArm::State x(angle(rng), angle(rng), velocity(rng), velocity(rng));
    const TwoLinkArm::Input input(u(rng), u(rng));
    const TwoLinkArm::State expected = dynamics.arm().Step(x, input);
    std::vector<double> next(4);
    ASSERT_TRUE(dynamics
                    .Step(std::vector<double>(x.data(), x.data() + 4),
                          std::vector<double>{input[0], input[1]}, absl::MakeSpan(next))
                    .ok());
    EXPECT_EQ(next[0], expected[0]);
    EXPECT_EQ(next[1], expected[1]);
    for (int j = 2; j < 4; ++j) {
      if (std::fabs(expected[j]) > 2.0 * M_PI) {
        EXPECT_EQ(next[j], std::copysign(2.0 * M_PI, expected[j]));
      } else {
        EXPECT_EQ(next[j], expected[j]);
      }
    }
  }
  // Falling from near the top at 6.2 rad/s with the torque crosses the limit.
  std::vector<double> next(4);
  ASSERT_TRUE(dynamics
                  .Step(std::vector<double>{0.3, 0.0, 6.2, 0.0}, std::vector<double>{1.5, 0.0},
                        absl::MakeSpan(next))
                  .ok());
  EXPECT_EQ(next[2], 2.0 * M_PI);
}

TEST(TwoLinkDynamicsTest, StepBackwardInvertsStep) {
  const TwoLinkDynamics dynamics = MakeDynamics();
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), velocity(-2.0, 2.0);
  const TwoLinkTask task = MakeTask();
  for (int i = 0; i < 100; ++i) {
    const std::vector<double> x = {angle(rng), angle(rng), velocity(rng), velocity(rng)};
    std::vector<double> next(4), back(4);
    const absl::Span<const double> u = task.action(i % task.num_actions());
    ASSERT_TRUE(dynamics.Step(x, u, absl::MakeSpan(next)).ok());
    if (std::fabs(next[2]) >= 2.0 * M_PI || std::fabs(next[3]) >= 2.0 * M_PI) continue;
    ASSERT_TRUE(dynamics.StepBackward(next, u, absl::MakeSpan(back)).ok());
    for (int j = 0; j < 4; ++j) {
      EXPECT_NEAR(j < 2 ? WrapAngle(back[j] - x[j]) : back[j] - x[j], 0.0, 1e-6) << j;
    }
  }
}

TEST(TwoLinkTaskTest, EpisodeEndsAtTheStepLimit) {
  const TwoLinkDynamics dynamics = MakeDynamics();
  const TwoLinkTask task = MakeTask();
  absl::StatusOr<SimulatedEnvironment> env = SimulatedEnvironment::Create(dynamics, task);
  ASSERT_TRUE(env.ok()) << env.status();
  std::mt19937_64 rng(1);
  ASSERT_TRUE(env->Reset(rng).ok());
  EXPECT_EQ(env->state()[0], M_PI);
  StepOutcome outcome;
  do {
    absl::StatusOr<StepOutcome> step = env->Step(4);  // no torque: it hangs
    ASSERT_TRUE(step.ok()) << step.status();
    outcome = *step;
    EXPECT_EQ(outcome.reward, -1.0);
  } while (!outcome.ended());
  EXPECT_TRUE(outcome.truncated);
  EXPECT_EQ(env->steps(), 200);
}

TEST(TwoLinkTaskTest, OptionsAreValidated) {
  TwoLinkTaskOptions options;
  options.torques2.clear();
  EXPECT_NE(TwoLinkTask::Create(options).status().message().find("torques2"), std::string::npos);
  options = {};
  options.start = {0.0, 0.0};
  EXPECT_NE(TwoLinkTask::Create(options).status().message().find("start"), std::string::npos);
  TwoLinkDynamicsOptions dynamics;
  dynamics.max_velocity = -1.0;
  EXPECT_NE(TwoLinkDynamics::Create(dynamics).status().message().find("max_velocity"),
            std::string::npos);
}

}  // namespace
}  // namespace dynamem
