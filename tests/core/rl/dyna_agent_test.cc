#include "core/rl/dyna_agent.h"

#include <memory>
#include <random>
#include <vector>

#include "core/rl/environment.h"
#include "core/rl/exact_model.h"
#include "core/rl/learned_model.h"
#include "core/rl/runner.h"
#include "gtest/gtest.h"
#include "model_agent_testing.h"

namespace dynamem {
namespace {

std::unique_ptr<DynaAgent> LearnedDyna(const PendulumTask& task, std::vector<double> limit,
                                       TdAgentOptions options = {}) {
  LearnedModelOptions model;
  model.interval_limit = std::move(limit);
  return *DynaAgent::Create(options, PendulumQ(task), *LearnedModel::Create(task, model), task);
}

// Runs `trials` trials, checking that every real step costs exactly N_m model queries, and
// returns the share of discarded answers.
double DiscardedShare(DynaAgent& agent, const Dynamics& dynamics, const PendulumTask& task,
                      int trials, int first_step_without_discard = -1) {
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  std::mt19937_64 rng(1);
  int64_t last_queries = 0;
  int64_t discarded_at_k = -1;
  for (int t = 0; t < trials; ++t) {
    EXPECT_TRUE(env.Reset(rng).ok());
    int action = *agent.Start(env.state());
    // Start plans nothing: no real update yet.
    EXPECT_EQ(agent.counters().model_updates + agent.counters().model_discarded, last_queries);
    while (true) {
      const StepOutcome outcome = *env.Step(action);
      if (outcome.ended()) {
        EXPECT_TRUE(agent.End(outcome.reward, env.state(), outcome.terminal).ok());
      } else {
        action = *agent.Step(outcome.reward, env.state());
      }
      const AgentCounters& c = agent.counters();
      EXPECT_EQ(c.model_updates + c.model_discarded, last_queries + 3);
      EXPECT_EQ(agent.last_planned(), 3);
      last_queries = c.model_updates + c.model_discarded;
      if (first_step_without_discard >= 0 && c.real_updates == first_step_without_discard) {
        discarded_at_k = c.model_discarded;
      }
      if (outcome.ended()) break;
    }
  }
  if (first_step_without_discard >= 0) {
    // Once the memory holds K = 5 transitions, no answer was discarded.
    EXPECT_GE(discarded_at_k, 0);
    EXPECT_EQ(agent.counters().model_discarded, discarded_at_k);
  }
  return static_cast<double>(agent.counters().model_discarded) / last_queries;
}

TEST(DynaAgentTest, SpendsNmQueriesPerRealStepAndDiscardsOnlyBelowKWithoutALimit) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  const double inf = std::numeric_limits<double>::infinity();
  std::unique_ptr<DynaAgent> agent = LearnedDyna(task, {inf, inf});
  // The model observes a transition before planning on it, so from the 5th real step on the
  // memory holds K samples.
  const double share = DiscardedShare(*agent, dynamics, task, 5, /*first_step_without_discard=*/5);
  EXPECT_GT(agent->counters().model_discarded, 0);  // the first 4 steps
  EXPECT_LT(share, 0.05);
}

TEST(DynaAgentTest, TighterLimitsDiscardMore) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  std::unique_ptr<DynaAgent> tight = LearnedDyna(task, {0.001, 0.01});
  std::unique_ptr<DynaAgent> resolution = LearnedDyna(task, {0.01, 0.1});
  std::unique_ptr<DynaAgent> tile = LearnedDyna(task, {0.2094, 2.0944});
  const double tight_share = DiscardedShare(*tight, dynamics, task, 20);
  const double resolution_share = DiscardedShare(*resolution, dynamics, task, 20);
  const double tile_share = DiscardedShare(*tile, dynamics, task, 20);
  EXPECT_GT(tight_share, resolution_share);
  EXPECT_GT(resolution_share, tile_share);
  EXPECT_GT(tile_share, 0.0);
  RecordProperty("discarded_tight", std::to_string(tight_share));
  RecordProperty("discarded_tile", std::to_string(tile_share));
}

TEST(DynaAgentTest, ExactModelAcceptsEveryAnswer) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  std::unique_ptr<DynaAgent> agent =
      *DynaAgent::Create(TdAgentOptions(), PendulumQ(task),
                         std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task);
  EXPECT_EQ(DiscardedShare(*agent, dynamics, task, 3), 0.0);
  EXPECT_EQ(agent->counters().model_updates, 3 * agent->counters().real_updates);
}

TEST(DynaAgentTest, TimeBudgetReportsTheTransitionsItMade) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  TdAgentOptions options;
  options.planning.max_transitions = -1;
  options.planning.max_seconds = 50e-6;
  std::unique_ptr<DynaAgent> agent =
      *DynaAgent::Create(options, PendulumQ(task),
                         std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task);
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  std::mt19937_64 rng(1);
  ASSERT_TRUE(env.Reset(rng).ok());
  int action = *agent->Start(env.state());
  int64_t planned = 0;
  for (int k = 0; k < 20; ++k) {
    const StepOutcome outcome = *env.Step(action);
    ASSERT_FALSE(outcome.ended());
    action = *agent->Step(outcome.reward, env.state());
    EXPECT_GT(agent->last_planned(), 0);
    planned += agent->last_planned();
  }
  EXPECT_EQ(agent->counters().model_updates, planned);
}

TEST(DynaAgentTest, RejectsMissingParts) {
  const PendulumTask task = *PendulumTask::Create();
  EXPECT_FALSE(DynaAgent::Create(TdAgentOptions(), PendulumQ(task), nullptr, task).ok());
  EXPECT_FALSE(DynaAgent::Create(TdAgentOptions(), nullptr,
                                 *LearnedModel::Create(task, LearnedModelOptions()), task)
                   .ok());
}

}  // namespace
}  // namespace dynamem
