// The shortened learning run of the model-learning agents with the thesis' settings (Section
// 4-4): on the DCSC pendulum, LA Dyna and PS with the tile limit [0.2094, 2.0944] collect more
// reward than SARSA over the early trials, with the same seeds for all three.
#include <memory>
#include <vector>

#include "core/rl/agent_factory.h"
#include "core/rl/environment.h"
#include "core/rl/runner.h"
#include "core/sim/pendulum.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

constexpr int kRuns = 4;
constexpr int kTrials = 200;
constexpr int kEarly = 100;

// The mean reward per trial over the first kEarly trials, averaged over kRuns seeded runs.
double EarlyReward(AgentKind kind) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  double total = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    AgentConfig config;
    config.kind = kind;
    config.limit = IntervalLimit::kTile;
    config.td.seed = 100 + run;
    config.q.seed = 200 + run;
    std::unique_ptr<TdAgent> agent = *MakeAgent(config, task, &dynamics);
    SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
    RunOptions options;
    options.num_trials = kTrials;
    options.seed = run;
    const std::vector<TrialRecord> records = *RunTrials(env, *agent, options);
    for (int t = 0; t < kEarly; ++t) total += records[t].reward;
  }
  return total / (kRuns * kEarly);
}

TEST(ModelAgentsPendulumTest, LaDynaAndPsWithTheTileLimitBeatSarsaEarly) {
  const double sarsa = EarlyReward(AgentKind::kSarsa);
  const double ladyna = EarlyReward(AgentKind::kLaDyna);
  const double ps = EarlyReward(AgentKind::kPs);
  RecordProperty("sarsa", std::to_string(sarsa));
  RecordProperty("ladyna", std::to_string(ladyna));
  RecordProperty("ps", std::to_string(ps));
  EXPECT_GT(ladyna, sarsa);
  EXPECT_GT(ps, sarsa);
}

}  // namespace
}  // namespace dynamem
