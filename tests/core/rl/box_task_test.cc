// BoxTask: goal and failure boxes (closed, half-open) by brute force, the start box, and the
// known rewards against their references (the pendulum's LQR reward).
#include "core/rl/box_task.h"

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "core/sim/pendulum.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

BoxTaskOptions TwoDimensional() {
  BoxTaskOptions box;
  box.space.lower = {-M_PI, -10.0};
  box.space.upper = {M_PI, 10.0};
  box.space.periodic = {true, false};
  box.actions = {{-1.0}, {1.0}};
  return box;
}

TEST(BoxTaskTest, GoalAndFailureBoxes) {
  BoxTaskOptions box = TwoDimensional();
  box.goals.push_back({{-0.1, -0.5}, {0.1, 0.5}});
  box.goals.push_back({{3.0, 5.0}, {kInf, kInf}});  // half-open
  box.safe = {{-kInf, -8.0}, {kInf, 8.0}};
  const BoxTask task = *BoxTask::Create(box);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> theta(-10.0, 10.0), omega(-12.0, 12.0);
  for (int i = 0; i < 10000; ++i) {
    const std::vector<double> s = {theta(rng), omega(rng)};
    const double wrapped = std::remainder(s[0], 2 * M_PI);
    const bool goal =
        (std::fabs(wrapped) <= 0.1 && std::fabs(s[1]) <= 0.5) || (wrapped >= 3.0 && s[1] >= 5.0);
    const bool failure = std::fabs(s[1]) > 8.0;
    EXPECT_EQ(task.InGoal(s), goal) << s[0] << " " << s[1];
    EXPECT_EQ(task.IsFailure(s), failure);
    EXPECT_EQ(task.IsTerminal(s), goal || failure);
  }
  // Closed bounds: the boundary is inside.
  EXPECT_TRUE(task.InGoal(std::vector<double>{0.1, 0.5}));
  EXPECT_FALSE(task.IsFailure(std::vector<double>{0.0, 8.0}));
  EXPECT_TRUE(task.IsFailure(std::vector<double>{0.0, std::nextafter(8.0, 9.0)}));
}

TEST(BoxTaskTest, StartBox) {
  BoxTaskOptions box = TwoDimensional();
  const BoxTask middle = *BoxTask::Create(box);
  std::mt19937_64 rng(1);
  std::vector<double> s(2);
  middle.Start(rng, absl::MakeSpan(s));
  EXPECT_EQ(s, (std::vector<double>{0.0, 0.0}));
  box.start = {{0.5, 2.0}, {1.0, 2.0}};
  const BoxTask random = *BoxTask::Create(box);
  for (int i = 0; i < 100; ++i) {
    random.Start(rng, absl::MakeSpan(s));
    EXPECT_GE(s[0], 0.5);
    EXPECT_LE(s[0], 1.0);
    EXPECT_EQ(s[1], 2.0);
  }
}

TEST(BoxTaskTest, QuadraticRewardIsThePendulums) {
  const PendulumTask pendulum = *PendulumTask::Create();
  BoxTaskOptions box;
  box.space = pendulum.state_space();
  box.actions = {{-3.0}, {0.0}, {3.0}};
  box.reward.kind = RewardKind::kQuadratic;
  box.reward.state_weights = {5.0, 0.1};
  box.reward.action_weights = {0.01};
  const BoxTask task = *BoxTask::Create(box);
  EXPECT_TRUE(task.reward_known());
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> theta(-7.0, 7.0), omega(-30.0, 30.0);
  for (int i = 0; i < 10000; ++i) {
    const std::vector<double> s = {theta(rng), omega(rng)}, next = {theta(rng), omega(rng)};
    for (int a = 0; a < 3; ++a) {
      // Equal up to the rounding of two ways of wrapping an angle.
      const double expected = pendulum.Reward(s, a, next);
      EXPECT_NEAR(task.Reward(s, a, next), expected, 1e-12 * std::fabs(expected));
    }
  }
}

TEST(BoxTaskTest, ConstantRewardWithGoalAndFailure) {
  BoxTaskOptions box = TwoDimensional();
  box.goals.push_back({{-0.1, -0.5}, {0.1, 0.5}});
  box.safe = {{-kInf, -8.0}, {kInf, 8.0}};
  box.reward.kind = RewardKind::kConstant;
  box.reward.step = -1.0;
  box.reward.goal = 10.0;
  box.reward.failure = -100.0;
  const BoxTask task = *BoxTask::Create(box);
  const std::vector<double> s = {1.0, 1.0};
  EXPECT_EQ(task.Reward(s, 0, std::vector<double>{1.0, 1.0}), -1.0);
  EXPECT_EQ(task.Reward(s, 0, std::vector<double>{0.0, 0.0}), 10.0);
  EXPECT_EQ(task.Reward(s, 1, std::vector<double>{0.0, 9.0}), -100.0);
  box.reward.kind = RewardKind::kLearned;
  EXPECT_EQ(BoxTask::Create(box)->Reward(s, 0, std::vector<double>{0.0, 0.0}), 0.0);
  EXPECT_FALSE(BoxTask::Create(box)->reward_known());
}

TEST(BoxTaskTest, ValidateNamesTheField) {
  BoxTaskOptions box = TwoDimensional();
  box.goals.push_back({{0.0}, {1.0}});
  EXPECT_NE(BoxTask::Create(box).status().message().find("goals[0]"), absl::string_view::npos);
  box = TwoDimensional();
  box.safe = {{1.0, 0.0}, {0.0, 1.0}};
  EXPECT_NE(BoxTask::Create(box).status().message().find("safe.lower[0]"), absl::string_view::npos);
  box = TwoDimensional();
  box.reward.kind = RewardKind::kQuadratic;
  box.reward.state_weights = {1.0};
  EXPECT_NE(BoxTask::Create(box).status().message().find("state_weights"), absl::string_view::npos);
  box = TwoDimensional();
  box.start = {{0.0, -kInf}, {0.0, 0.0}};
  EXPECT_NE(BoxTask::Create(box).status().message().find("start"), absl::string_view::npos);
  box = TwoDimensional();
  box.max_steps = 0;
  EXPECT_NE(BoxTask::Create(box).status().message().find("max_steps"), absl::string_view::npos);
}

}  // namespace
}  // namespace dynamem
