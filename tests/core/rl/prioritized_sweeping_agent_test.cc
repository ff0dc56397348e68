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

// One real step of PS on the exact model, replayed by hand on a value function with the same
// seed: the real update of (s0, a0), its insertion, the pop, the lead-ins s-bar_b one step
// backwards from s0 under each action b, each updated towards r-bar + gamma Q(s0, a0).
TEST(PrioritizedSweepingAgentTest, OneStepMatchesAlgorithm4ByHand) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  const TdAgentOptions options = GreedyOptions();
  std::unique_ptr<PrioritizedSweepingAgent> agent = *PrioritizedSweepingAgent::Create(
      options, PrioritizedSweepingOptions(), PendulumQ(task),
      std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task);
  std::unique_ptr<LinearQFunction> ref = PendulumQ(task);

  const std::vector<double> s0 = {2.0, 1.5};
  const int a0 = *agent->Start(s0);
  EXPECT_EQ(a0, GreedyAt(*ref, s0));
  EXPECT_EQ(agent->counters().model_updates, 0);
  std::vector<double> s1(2);
  ASSERT_TRUE(dynamics.Step(s0, task.action(a0), absl::MakeSpan(s1)).ok());
  const double r = task.Reward(s0, a0, s1);
  ASSERT_TRUE(agent->Step(r, s1).ok());

  const double gamma = options.gamma;
  const int a1 = GreedyAt(*ref, s1);
  const double real_delta = UpdateTowards(*ref, s0, a0, r + gamma * ValuesAt(*ref, s1)[a1]);
  std::vector<double> priorities;
  std::vector<std::vector<double>> lead_states;
  for (int b = 0; b < 3; ++b) {
    std::vector<double> bar(2);
    ASSERT_TRUE(dynamics.StepBackward(s0, task.action(b), absl::MakeSpan(bar)).ok());
    const double target = task.Reward(bar, b, s0) + gamma * ValuesAt(*ref, s0)[a0];
    priorities.push_back(std::abs(UpdateTowards(*ref, bar, b, target)));
    lead_states.push_back(bar);
  }
  EXPECT_GT(std::abs(real_delta), 0.0);
  EXPECT_EQ(agent->counters().model_updates, 3);
  EXPECT_EQ(agent->counters().model_discarded, 0);
  for (int b = 0; b < 3; ++b) {
    const std::vector<double> got = ValuesAt(agent->q_function(), lead_states[b]);
    const std::vector<double> want = ValuesAt(*ref, lead_states[b]);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(got[a], want[a], 1e-12) << b << " " << a;
  }
  // The real pair was popped; the three lead-ins wait, highest |delta| first.
  SweepQueue queue = agent->queue();
  ASSERT_EQ(queue.size(), 3u);
  std::vector<int> order = {0, 1, 2};
  std::stable_sort(order.begin(), order.end(),
                   [&](int x, int y) { return priorities[x] > priorities[y]; });
  SweepEntry entry;
  for (int b : order) {
    ASSERT_TRUE(queue.Pop(&entry));
    EXPECT_EQ(entry.action, b);
    EXPECT_NEAR(entry.priority, priorities[b], 1e-12);
    EXPECT_NEAR(entry.state[0], lead_states[b][0], 1e-12);
    EXPECT_NEAR(entry.state[1], lead_states[b][1], 1e-12);
  }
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
