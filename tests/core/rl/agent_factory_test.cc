#include "core/rl/agent_factory.h"

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/rl/environment.h"
#include "core/rl/learned_model.h"
#include "core/rl/model_based_agent.h"
#include "core/rl/prioritized_sweeping_agent.h"
#include "core/rl/runner.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/pendulum.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(AgentFactoryTest, NamesRoundTrip) {
  for (const char* name : {"sarsa", "qlearning", "dyna", "ps", "ladyna", "dyna-exact"}) {
    absl::StatusOr<AgentKind> kind = ParseAgentKind(name);
    ASSERT_TRUE(kind.ok()) << name;
    EXPECT_EQ(AgentKindName(*kind), name);
  }
  for (const char* name : {"tight", "resolution", "tile", "none"}) {
    absl::StatusOr<IntervalLimit> limit = ParseIntervalLimit(name);
    ASSERT_TRUE(limit.ok()) << name;
    EXPECT_EQ(IntervalLimitName(*limit), name);
  }
  EXPECT_FALSE(ParseAgentKind("dyna_exact").ok());
  EXPECT_FALSE(ParseIntervalLimit("loose").ok());
  EXPECT_TRUE(UsesLearnedModel(AgentKind::kPs));
  EXPECT_FALSE(UsesLearnedModel(AgentKind::kDynaExact));
}

TEST(AgentFactoryTest, LimitValuesAreTheThesis) {
  EXPECT_EQ(*IntervalLimitValues(IntervalLimit::kTight, 2), (std::vector<double>{0.001, 0.01}));
  EXPECT_EQ(*IntervalLimitValues(IntervalLimit::kResolution, 2), (std::vector<double>{0.01, 0.1}));
  EXPECT_EQ(*IntervalLimitValues(IntervalLimit::kTile, 2), (std::vector<double>{0.2094, 2.0944}));
  const std::vector<double> none = *IntervalLimitValues(IntervalLimit::kNone, 4);
  ASSERT_EQ(none.size(), 4u);
  for (double v : none) EXPECT_TRUE(std::isinf(v));
  EXPECT_FALSE(IntervalLimitValues(IntervalLimit::kTile, 4).ok());
}

TEST(AgentFactoryTest, EveryKindRunsATrialOnThePendulum) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  for (const char* name : {"sarsa", "qlearning", "dyna", "ps", "ladyna", "dyna-exact"}) {
    AgentConfig config;
    config.kind = *ParseAgentKind(name);
    int64_t observed = 0;
    config.on_model_update = [&observed](absl::Span<const double>, int) { ++observed; };
    absl::StatusOr<std::unique_ptr<TdAgent>> agent = MakeAgent(config, task, &dynamics);
    ASSERT_TRUE(agent.ok()) << name << ": " << agent.status();
    SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
    RunOptions run;
    run.num_trials = 2;
    ASSERT_TRUE(RunTrials(env, **agent, run).ok()) << name;
    const AgentCounters& c = (*agent)->counters();
    EXPECT_EQ(c.real_updates, 200) << name;  // no goal in the first two trials
    EXPECT_EQ(observed, c.model_updates) << name;
    if (config.kind == AgentKind::kSarsa || config.kind == AgentKind::kQLearning) {
      EXPECT_EQ(c.model_updates, 0) << name;
      EXPECT_EQ((*agent)->options().rule,
                config.kind == AgentKind::kSarsa ? TdRule::kSarsa : TdRule::kQLearning);
    } else {
      EXPECT_GT(c.model_updates, 0) << name;
      EXPECT_LE(c.model_updates + c.model_discarded, 3 * c.real_updates + 3 * c.trials) << name;
    }
  }
}

TEST(AgentFactoryTest, RejectsInconsistentConfigs) {
  const PendulumTask task = *PendulumTask::Create();
  AgentConfig config;
  config.kind = AgentKind::kDynaExact;
  EXPECT_FALSE(MakeAgent(config, task, nullptr).ok());
  config.kind = AgentKind::kDyna;
  config.model.interval_limit = {1.0};  // one entry for two state dimensions
  EXPECT_FALSE(MakeAgent(config, task, nullptr).ok());
  config.model.interval_limit.clear();
  config.td.alpha = 0.0;
  EXPECT_FALSE(MakeAgent(config, task, nullptr).ok());
}

// Dyna and LA Dyna never ask for lead-ins: without the lead-in memory they learn bit for bit as
// with it. Prioritized sweeping needs it, and says so when it is switched off.
TEST(AgentFactoryTest, LeadInsAreOptionalForTheAgentsThatDoNotSweep) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  for (AgentKind kind : {AgentKind::kDyna, AgentKind::kLaDyna}) {
    std::string learned[2];
    for (bool lead_ins : {true, false}) {
      AgentConfig config;
      config.kind = kind;
      config.model.lead_ins = lead_ins;
      std::unique_ptr<TdAgent> agent = *MakeAgent(config, task, &dynamics);
      SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
      RunOptions run;
      run.num_trials = 3;
      ASSERT_TRUE(RunTrials(env, *agent, run).ok());
      const auto& model =
          dynamic_cast<const LearnedModel&>(dynamic_cast<ModelBasedAgent&>(*agent).model());
      EXPECT_EQ(model.transitions().has_lead_ins(), lead_ins);
      ASSERT_TRUE(agent->SaveState(&learned[lead_ins]).ok());
    }
    EXPECT_EQ(learned[0], learned[1]) << AgentKindName(kind);
  }
  AgentConfig config;
  config.kind = AgentKind::kPs;
  config.model.lead_ins = false;
  const absl::StatusOr<std::unique_ptr<TdAgent>> agent = MakeAgent(config, task, &dynamics);
  EXPECT_EQ(agent.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(agent.status().message(), ::testing::HasSubstr("model.lead_ins"));
  // Built directly, the agent refuses such a model too, before its first step.
  LearnedModelOptions forward_only;
  forward_only.lead_ins = false;
  const absl::StatusOr<std::unique_ptr<PrioritizedSweepingAgent>> direct =
      PrioritizedSweepingAgent::Create(TdAgentOptions(), PrioritizedSweepingOptions(),
                                       *MakeTileCodedQ(task, TileCodedQOptions()),
                                       *LearnedModel::Create(task, forward_only), task);
  EXPECT_EQ(direct.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(direct.status().message(), ::testing::HasSubstr("lead_ins"));
}

// A given model.interval_limit is the model's, whatever `limit` names.
TEST(AgentFactoryTest, AGivenIntervalLimitOverridesTheNamedOne) {
  const PendulumTask task = *PendulumTask::Create();
  AgentConfig config;
  config.kind = AgentKind::kPs;
  config.limit = IntervalLimit::kTight;
  config.model.interval_limit = {0.5, 5.0};
  absl::StatusOr<std::unique_ptr<TdAgent>> agent = MakeAgent(config, task, nullptr);
  ASSERT_TRUE(agent.ok()) << agent.status();
  const auto& model =
      dynamic_cast<const LearnedModel&>(dynamic_cast<ModelBasedAgent&>(**agent).model());
  EXPECT_THAT(model.transitions().options().forward.interval_limit,
              ::testing::ElementsAre(0.5, 5.0, std::numeric_limits<double>::infinity()));
}

}  // namespace
}  // namespace dynamem
