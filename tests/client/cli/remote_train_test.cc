// Remote equals local: `dynamem train` through the real dynamemd learns, trial for trial, the
// learning curve of the same agent in-process (MakeAgent + RunTrials with the AgentConfig that
// `dynamem lab pendulum` builds for run 0 of seed 1), exactly, and a session trained twice
// continues where it stopped (trial numbers, exploration, value function, model).
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lab/pendulum_grid.h"
#include "core/rl/agent_factory.h"
#include "core/rl/environment.h"
#include "core/rl/runner.h"
#include "core/sim/pendulum.h"
#include "core/sim/two_link_task.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/remote_testing.h"

namespace dynamem {
namespace {

using ::dynamem::testing::JsonNumber;
using ::dynamem::testing::ReadTable;
using ::dynamem::testing::RunResult;
using ::testing::HasSubstr;

// The lab's RunOne (client/lab/pendulum_grid.cc) for run 0 of --seed 1, written out.
AgentConfig LabConfig(AgentKind kind) {
  const uint64_t seed = PendulumRunSeed(1, 0);
  AgentConfig config;
  config.kind = kind;
  config.limit = IntervalLimit::kTile;
  config.q.seed = seed;
  config.td.seed = seed + 2;
  config.td.planning.max_transitions = 3;
  return config;
}

std::vector<TrialRecord> LocalTrials(const Dynamics& dynamics, const Task& task,
                                     const AgentConfig& config, int trials) {
  absl::StatusOr<std::unique_ptr<TdAgent>> agent = MakeAgent(config, task, &dynamics);
  EXPECT_TRUE(agent.ok()) << agent.status();
  absl::StatusOr<SimulatedEnvironment> environment = SimulatedEnvironment::Create(dynamics, task);
  EXPECT_TRUE(environment.ok()) << environment.status();
  RunOptions options;
  options.num_trials = trials;
  options.seed = config.q.seed;  // the lab seeds the environment like the agent
  absl::StatusOr<std::vector<TrialRecord>> records = RunTrials(*environment, **agent, options);
  EXPECT_TRUE(records.ok()) << records.status();
  return records.ok() ? *records : std::vector<TrialRecord>();
}

std::vector<TrialRecord> LocalPendulum(AgentKind kind, int trials) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  return LocalTrials(dynamics, task, LabConfig(kind), trials);
}

// curve.csv (trial, reward, steps, model_updates, discarded, reached_goal) against the
// in-process records, exactly.
void ExpectSameCurve(const CsvTable& curve, const std::vector<TrialRecord>& local) {
  ASSERT_EQ(curve.header, (std::vector<std::string>{"trial", "reward", "steps", "model_updates",
                                                    "discarded", "reached_goal"}));
  ASSERT_EQ(curve.rows.size(), local.size());
  for (size_t t = 0; t < local.size(); ++t) {
    const std::vector<double>& row = curve.rows[t];
    EXPECT_EQ(row[0], t);
    EXPECT_EQ(row[1], local[t].reward) << "trial " << t;
    EXPECT_EQ(row[2], local[t].steps) << "trial " << t;
    EXPECT_EQ(row[3], local[t].model_updates) << "trial " << t;
    EXPECT_EQ(row[4], local[t].model_discarded) << "trial " << t;
    EXPECT_EQ(row[5], local[t].reached_goal ? 1 : 0) << "trial " << t;
  }
}

class ClientTrainTest : public ::dynamem::testing::RemoteTest,
                        public ::testing::WithParamInterface<const char*> {};

TEST_P(ClientTrainTest, RemoteEqualsLocal) {
  const std::string algo = GetParam();
  const std::string out = absl::StrCat(Dir(), "/", algo);
  ASSERT_NO_FATAL_FAILURE(Train(algo, algo, 30, out));
  ExpectSameCurve(ReadTable(out + "/curve.csv"), LocalPendulum(*ParseAgentKind(algo), 30));
}

INSTANTIATE_TEST_SUITE_P(Pendulum, ClientTrainTest, ::testing::Values("ps", "dyna", "sarsa"),
                         [](const ::testing::TestParamInfo<const char*>& param_info) {
                           return std::string(param_info.param);
                         });

class ClientTrainContinueTest : public ::dynamem::testing::RemoteTest {};

TEST_F(ClientTrainContinueTest, ASecondRunContinuesTheSession) {
  const std::string out = Dir() + "/continued";
  ASSERT_NO_FATAL_FAILURE(Train("continued", "ps", 15, out));
  const RunResult second = Remote(absl::StrCat(
      "train --env pendulum --algo ps --trials 15 --session continued --no-plots --out ", out));
  ASSERT_EQ(second.exit_code, 0) << second.err;
  EXPECT_THAT(second.out, HasSubstr("trials 15-29"));
  // The second run appended to the curve; together they are the uninterrupted 30 trials.
  ExpectSameCurve(ReadTable(out + "/curve.csv"), LocalPendulum(AgentKind::kPs, 30));
  const RunResult stats = Remote("stats --session continued --json");
  ASSERT_EQ(stats.exit_code, 0) << stats.err;
  EXPECT_EQ(JsonNumber(stats.out, "episodes"), 30);
  EXPECT_NEAR(*JsonNumber(stats.out, "epsilon"), EpsilonSchedule().At(29), 1e-15);
}

TEST_F(ClientTrainContinueTest, ContinuingWithOtherOptionsIsAnError) {
  ASSERT_NO_FATAL_FAILURE(Train("sarsa-session", "sarsa", 1, Dir() + "/sarsa"));
  const RunResult run =
      Remote("train --env pendulum --algo dyna --trials 1 --session sarsa-session");
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.err, HasSubstr("dynamem train: --session sarsa-session exists with other "
                                 "options than the flags describe"));
  EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
}

TEST_F(ClientTrainContinueTest, TwoLinkRemoteEqualsLocal) {
  const std::string out = Dir() + "/two-link";
  const RunResult run = Remote(absl::StrCat(
      "train --env two-link --algo sarsa --trials 3 --session arm --no-plots --out ", out));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const TwoLinkDynamics dynamics = *TwoLinkDynamics::Create();
  const TwoLinkTask task = *TwoLinkTask::Create();
  AgentConfig config = LabConfig(AgentKind::kSarsa);
  config.limit = IntervalLimit::kNone;
  config.q.tiles = {10, 10, 10, 10};
  ExpectSameCurve(ReadTable(out + "/curve.csv"), LocalTrials(dynamics, task, config, 3));
}

TEST_F(ClientTrainContinueTest, WritesTheCurvePlot) {
  const std::string out = Dir() + "/plot";
  const RunResult run = Remote(
      absl::StrCat("train --env pendulum --algo sarsa --trials 3 --session plotted --out ", out));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr(absl::StrCat("wrote ", out, "/curve.csv")));
  if (access("/usr/bin/python3", X_OK) == 0) {
    EXPECT_THAT(run.out, HasSubstr(absl::StrCat("wrote ", out, "/curve.png")));
  }
}

}  // namespace
}  // namespace dynamem
