// A shortened learning run with the thesis' settings (Sections 4-2 to 4-4-1): SARSA, alpha 0.8,
// gamma 0.98, epsilon max(0.1 * 0.99^n, 0.001), 20 tilings of 30 x 30 tiles with random
// displacements and weights uniform in [0, 1], on the DCSC pendulum from [pi, 0].
#include <algorithm>
#include <memory>
#include <vector>

#include "core/rl/runner.h"
#include "core/rl/td_agent.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/pendulum.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

struct Learned {
  FirstGoal first;
  double early = 0.0;  // mean reward of the first 20 trials
  double late = 0.0;   // mean reward of the last 20
  int late_goals = 0;
};

Learned LearnPendulum(TdRule rule, uint64_t seed, int trials) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  TileCodedQOptions q;
  q.seed = seed;
  TdAgentOptions options;
  options.rule = rule;
  options.seed = seed;
  absl::StatusOr<std::unique_ptr<TdAgent>> agent =
      TdAgent::Create(options, *MakeTileCodedQ(task, q));
  EXPECT_TRUE(agent.ok()) << agent.status();
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  RunOptions run;
  run.num_trials = trials;
  run.seed = seed;
  absl::StatusOr<std::vector<TrialRecord>> records = RunTrials(env, **agent, run);
  EXPECT_TRUE(records.ok()) << records.status();
  Learned learned;
  learned.first = FindFirstGoal(*records);
  for (int t = 0; t < 20; ++t) {
    learned.early += (*records)[t].reward / 20.0;
    const TrialRecord& late = (*records)[trials - 1 - t];
    learned.late += late.reward / 20.0;
    learned.late_goals += late.reached_goal;
  }
  return learned;
}

// Measured (Release, this machine): seeds 1, 2, 3 first reach the goal in trials 7, 37 and 30,
// after 0.38, 1.89 and 1.55 minutes of simulated learning time (the thesis: "about 3 minutes"
// on average); the whole test takes about 0.05 s, 0.3 to 0.6 microseconds per SARSA step.
TEST(SarsaPendulumTest, ReachesTheGoalWithinAFewHundredTrials) {
  for (uint64_t seed : {1, 2, 3}) {
    const Learned learned = LearnPendulum(TdRule::kSarsa, seed, 300);
    EXPECT_GE(learned.first.trial, 0) << "seed " << seed;
    EXPECT_LT(learned.first.trial, 200) << "seed " << seed;
    EXPECT_LT(learned.first.steps * 0.03 / 60.0, 10.0) << "minutes, seed " << seed;
    // By trial 300 nearly every trial swings up, collecting far more reward than at first
    // (about -3800 per trial hanging and swinging for 100 steps, -600 to -900 when it swings up).
    EXPECT_GE(learned.late_goals, 18) << "seed " << seed;
    EXPECT_GT(learned.late, learned.early + 1500.0) << "seed " << seed;
  }
}

TEST(QLearningPendulumTest, AlsoLearnsTheSwingUp) {
  const Learned learned = LearnPendulum(TdRule::kQLearning, 1, 300);
  EXPECT_GE(learned.first.trial, 0);
  EXPECT_GE(learned.late_goals, 18);
  EXPECT_GT(learned.late, learned.early + 1500.0);
}

}  // namespace
}  // namespace dynamem
