#include "core/rl/prioritized_sweeping_agent.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "core/rl/environment.h"
#include "core/rl/exact_model.h"
#include "gtest/gtest.h"
#include "model_agent_testing.h"

namespace dynamem {
namespace {

// Prioritized sweeping replayed by hand on a value function with the same seed, on the exact
// model (lead-ins one step backwards) with epsilon 0: per real step, the real update of (s, a),
// its insertion with |delta|, the pop of the highest pair (s-p, a-p), and the update of each
// lead-in s-bar_b of s-p towards r-bar + gamma times the bootstrap value, each pushed with its
// own |delta|. The bootstrap value is max_b Q(s-p, b) (kPolicy, greedy) or Q(s-p, a-p)
// (kPoppedPair). Over several steps the popped pairs include lead-ins, whose action is not the
// greedy one, so the two readings part.
void ExpectMatchesReplay(LeadInBootstrap bootstrap) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  const TdAgentOptions options = GreedyOptions();
  PrioritizedSweepingOptions ps;
  ps.bootstrap = bootstrap;
  std::unique_ptr<PrioritizedSweepingAgent> agent = *PrioritizedSweepingAgent::Create(
      options, ps, PendulumQ(task),
      std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task);
  std::unique_ptr<LinearQFunction> ref = PendulumQ(task);
  SweepQueue ref_queue(ps.queue_capacity);
  const double gamma = options.gamma;

  std::vector<double> s = {2.0, 1.5};
  int a = *agent->Start(s);
  ASSERT_EQ(a, GreedyAt(*ref, s));
  EXPECT_EQ(agent->counters().model_updates, 0);
  std::vector<std::vector<double>> updated;  // every state the replay changed
  int popped_non_greedy = 0;
  constexpr int kSteps = 12;
  for (int k = 0; k < kSteps; ++k) {
    std::vector<double> next(2);
    ASSERT_TRUE(dynamics.Step(s, task.action(a), absl::MakeSpan(next)).ok());
    ASSERT_FALSE(task.IsTerminal(next));
    const double r = task.Reward(s, a, next);
    const int next_action = GreedyAt(*ref, next);
    const double real_delta =
        UpdateTowards(*ref, s, a, r + gamma * ValuesAt(*ref, next)[next_action]);
    ref_queue.Push(s, a, std::abs(real_delta));
    updated.push_back(s);
    SweepEntry popped;
    ASSERT_TRUE(ref_queue.Pop(&popped));
    popped_non_greedy += popped.action != GreedyAt(*ref, popped.state);
    for (int b = 0; b < 3; ++b) {
      std::vector<double> bar(2);
      ASSERT_TRUE(dynamics.StepBackward(popped.state, task.action(b), absl::MakeSpan(bar)).ok());
      const std::vector<double> values = ValuesAt(*ref, popped.state);
      const double value = bootstrap == LeadInBootstrap::kPolicy
                               ? *std::max_element(values.begin(), values.end())
                               : values[popped.action];
      const double target = task.Reward(bar, b, popped.state) + gamma * value;
      ref_queue.Push(bar, b, std::abs(UpdateTowards(*ref, bar, b, target)));
      updated.push_back(bar);
    }
    const absl::StatusOr<int> got_action = agent->Step(r, next);
    ASSERT_TRUE(got_action.ok());
    ASSERT_EQ(*got_action, next_action) << "step " << k;
    s = next;
    a = next_action;
  }
  EXPECT_GT(popped_non_greedy, 0) << "the replay never popped a non-greedy pair";
  EXPECT_EQ(agent->counters().model_updates, 3 * kSteps);
  EXPECT_EQ(agent->counters().model_discarded, 0);
  for (const std::vector<double>& state : updated) {
    const std::vector<double> got = ValuesAt(agent->q_function(), state);
    const std::vector<double> want = ValuesAt(*ref, state);
    for (int b = 0; b < 3; ++b) EXPECT_NEAR(got[b], want[b], 1e-9) << state[0] << " " << b;
  }
  SweepQueue queue = agent->queue();
  ASSERT_EQ(queue.size(), ref_queue.size());
  SweepEntry got, want;
  while (ref_queue.Pop(&want)) {
    ASSERT_TRUE(queue.Pop(&got));
    EXPECT_EQ(got.action, want.action);
    EXPECT_NEAR(got.priority, want.priority, 1e-9);
    EXPECT_NEAR(got.state[0], want.state[0], 1e-12);
    EXPECT_NEAR(got.state[1], want.state[1], 1e-12);
  }
}

TEST(PrioritizedSweepingAgentTest, PolicyBootstrapMatchesReplay) {
  ExpectMatchesReplay(LeadInBootstrap::kPolicy);
}

TEST(PrioritizedSweepingAgentTest, PoppedPairBootstrapMatchesReplay) {
  ExpectMatchesReplay(LeadInBootstrap::kPoppedPair);
}

TEST(PrioritizedSweepingAgentTest, ParsesBootstrapNames) {
  for (LeadInBootstrap b : {LeadInBootstrap::kPolicy, LeadInBootstrap::kPoppedPair}) {
    EXPECT_EQ(*ParseLeadInBootstrap(LeadInBootstrapName(b)), b);
  }
  EXPECT_FALSE(ParseLeadInBootstrap("max").ok());
}

// The queue stays within its bound over a run, and each real step grants N_m = 3 lead-in
// candidates (a popped pair's three actions).
TEST(PrioritizedSweepingAgentTest, QueueBoundAndBudgetOverARun) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  PrioritizedSweepingOptions ps;
  ps.queue_capacity = 20;
  std::unique_ptr<PrioritizedSweepingAgent> agent = *PrioritizedSweepingAgent::Create(
      TdAgentOptions(), ps, PendulumQ(task),
      std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task);
  SimulatedEnvironment env = *SimulatedEnvironment::Create(dynamics, task);
  std::mt19937_64 rng(1);
  ASSERT_TRUE(env.Reset(rng).ok());
  int action = *agent->Start(env.state());
  for (int k = 0; k < 60; ++k) {
    const StepOutcome outcome = *env.Step(action);
    ASSERT_FALSE(outcome.ended());
    action = *agent->Step(outcome.reward, env.state());
    EXPECT_LE(agent->queue().size(), 20u);
    EXPECT_EQ(agent->last_planned(), 3);
  }
  EXPECT_EQ(agent->counters().model_updates, 3 * 60);
  EXPECT_GT(agent->queue().dropped(), 0);
}

TEST(PrioritizedSweepingAgentTest, RejectsBadOptions) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  PrioritizedSweepingOptions ps;
  ps.queue_capacity = 0;
  EXPECT_FALSE(PrioritizedSweepingAgent::Create(
                   TdAgentOptions(), ps, PendulumQ(task),
                   std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task)
                   .ok());
  ps.queue_capacity = 10;
  ps.min_priority = -1.0;
  EXPECT_FALSE(PrioritizedSweepingAgent::Create(
                   TdAgentOptions(), ps, PendulumQ(task),
                   std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task)
                   .ok());
}

}  // namespace
}  // namespace dynamem
