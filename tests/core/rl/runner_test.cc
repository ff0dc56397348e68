#include "core/rl/runner.h"

#include <memory>
#include <vector>

#include "core/rl/td_agent.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/pendulum.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

class RunnerTest : public ::testing::Test {
 protected:
  RunnerTest() : dynamics_(*PendulumDynamics::Create()), task_(*PendulumTask::Create()) {}

  std::unique_ptr<TdAgent> Sarsa(uint64_t seed) {
    TileCodedQOptions q;
    q.seed = seed;
    TdAgentOptions options;
    options.seed = seed;
    absl::StatusOr<std::unique_ptr<TdAgent>> agent =
        TdAgent::Create(options, *MakeTileCodedQ(task_, q));
    EXPECT_TRUE(agent.ok()) << agent.status();
    return *std::move(agent);
  }

  std::vector<TrialRecord> Run(uint64_t seed, int trials) {
    std::unique_ptr<TdAgent> agent = Sarsa(seed);
    SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics_, task_);
    RunOptions options;
    options.num_trials = trials;
    options.seed = seed;
    absl::StatusOr<std::vector<TrialRecord>> records = RunTrials(env, *agent, options);
    EXPECT_TRUE(records.ok()) << records.status();
    int64_t updates = 0;
    for (const TrialRecord& r : *records) updates += r.real_updates;
    EXPECT_EQ(updates, agent->counters().real_updates);
    EXPECT_EQ(agent->counters().trials, trials);
    return *records;
  }

  PendulumDynamics dynamics_;
  PendulumTask task_;
};

TEST_F(RunnerTest, RecordsEachTrialConsistently) {
  const std::vector<TrialRecord> records = Run(1, 30);
  ASSERT_EQ(records.size(), 30u);
  for (const TrialRecord& r : records) {
    EXPECT_GE(r.steps, 1);
    EXPECT_LE(r.steps, 100);
    if (!r.reached_goal) {
      EXPECT_EQ(r.steps, 100);  // only the step limit ends a failed trial
    }
    EXPECT_EQ(r.real_updates, r.steps);  // one TD update per real step
    EXPECT_EQ(r.model_updates, 0);
    EXPECT_LT(r.reward, 0.0);
    EXPECT_GT(r.mean_step_us, 0.0);
    EXPECT_GE(r.max_step_us, r.mean_step_us);
  }
}

TEST_F(RunnerTest, SameSeedSameRunOtherSeedOtherRun) {
  const std::vector<TrialRecord> a = Run(3, 20), b = Run(3, 20), c = Run(4, 20);
  bool differs = false;
  for (size_t t = 0; t < a.size(); ++t) {
    EXPECT_EQ(a[t].reward, b[t].reward);
    EXPECT_EQ(a[t].steps, b[t].steps);
    EXPECT_EQ(a[t].reached_goal, b[t].reached_goal);
    differs |= a[t].reward != c[t].reward;
  }
  EXPECT_TRUE(differs);
}

TEST(FindFirstGoalTest, CountsStepsThroughTheFirstSuccess) {
  std::vector<TrialRecord> records(4);
  records[0].steps = 100;
  records[1].steps = 100;
  records[2].steps = 40;
  records[2].reached_goal = true;
  records[3].steps = 30;
  records[3].reached_goal = true;
  const FirstGoal first = FindFirstGoal(records);
  EXPECT_EQ(first.trial, 2);
  EXPECT_EQ(first.steps, 240);
  records[2].reached_goal = records[3].reached_goal = false;
  EXPECT_EQ(FindFirstGoal(records).trial, -1);
}

TEST(RunOptionsTest, Validates) {
  RunOptions options;
  options.num_trials = 0;
  EXPECT_NE(options.Validate().message().find("num_trials"), std::string::npos);
}

}  // namespace
}  // namespace dynamem
