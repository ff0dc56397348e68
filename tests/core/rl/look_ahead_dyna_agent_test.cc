#include "core/rl/look_ahead_dyna_agent.h"

#include <memory>
#include <vector>

#include "core/rl/exact_model.h"
#include "gtest/gtest.h"
#include "model_agent_testing.h"

namespace dynamem {
namespace {

// Replays Algorithm 6 lines 6-11 by hand on `ref` from (s, a): s-hat' = f(s, a), then for each b
// Q(s-hat', b) towards r + gamma Q(s-hat'', b'), b' greedy at s-hat''. Returns s-hat'.
std::vector<double> LookAheadByHand(const PendulumDynamics& dynamics, const PendulumTask& task,
                                    QFunction& ref, const std::vector<double>& s, int a) {
  std::vector<double> next(2), next_next(2);
  EXPECT_TRUE(dynamics.Step(s, task.action(a), absl::MakeSpan(next)).ok());
  for (int b = 0; b < 3; ++b) {
    EXPECT_TRUE(dynamics.Step(next, task.action(b), absl::MakeSpan(next_next)).ok());
    EXPECT_FALSE(task.IsTerminal(next_next));
    const double target =
        task.Reward(next, b, next_next) +
        TdAgentOptions().gamma * ValuesAt(ref, next_next)[GreedyAt(ref, next_next)];
    UpdateTowards(ref, next, b, target);
  }
  return next;
}

void ExpectSameValues(const QFunction& got, const QFunction& want, const std::vector<double>& at) {
  const std::vector<double> g = ValuesAt(got, at);
  const std::vector<double> w = ValuesAt(want, at);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(g[a], w[a], 1e-12) << "action " << a;
}

TEST(LookAheadDynaAgentTest, StartAndFirstStepMatchAlgorithm6ByHand) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  std::unique_ptr<LookAheadDynaAgent> agent = *LookAheadDynaAgent::Create(
      GreedyOptions(), PendulumQ(task),
      std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)), task);
  std::unique_ptr<LinearQFunction> ref = PendulumQ(task);
  const std::vector<double> initial_q = ValuesAt(*ref, {2.0, 1.5});

  // Iteration 0, lines 3-11: the look-ahead from (s0, a0) happens at Start.
  const std::vector<double> s0 = {2.0, 1.5};
  const int a0 = *agent->Start(s0);
  ASSERT_EQ(a0, GreedyAt(*ref, s0));
  const std::vector<double> predicted1 = LookAheadByHand(dynamics, task, *ref, s0, a0);
  EXPECT_EQ(agent->counters().model_updates, 3);
  EXPECT_EQ(agent->counters().real_updates, 0);
  ExpectSameValues(agent->q_function(), *ref, predicted1);

  // Lines 12-14 of iteration 0 (the real update), then lines 3-11 of iteration 1 from
  // (s1, a1): the exact model's s-hat' is the real s1.
  std::vector<double> s1(2);
  ASSERT_TRUE(dynamics.Step(s0, task.action(a0), absl::MakeSpan(s1)).ok());
  EXPECT_EQ(s1, predicted1);
  const double r = task.Reward(s0, a0, s1);
  const int a1 = *agent->Step(r, s1);
  const int ref_a1 = GreedyAt(*ref, s1);
  EXPECT_EQ(a1, ref_a1);
  UpdateTowards(*ref, s0, a0, r + TdAgentOptions().gamma * ValuesAt(*ref, s1)[ref_a1]);
  const std::vector<double> predicted2 = LookAheadByHand(dynamics, task, *ref, s1, a1);
  EXPECT_EQ(agent->counters().model_updates, 6);
  EXPECT_EQ(agent->counters().real_updates, 1);
  ExpectSameValues(agent->q_function(), *ref, predicted2);
  ExpectSameValues(agent->q_function(), *ref, s0);
  ExpectSameValues(agent->q_function(), *ref, predicted1);
  // The updates did change the values (the check is not of an untouched function).
  EXPECT_NE(ValuesAt(agent->q_function(), s0), initial_q);

  // The last transition of a trial has no next action: nothing to look ahead from.
  std::vector<double> s2(2);
  ASSERT_TRUE(dynamics.Step(s1, task.action(a1), absl::MakeSpan(s2)).ok());
  ASSERT_TRUE(agent->End(task.Reward(s1, a1, s2), s2, false).ok());
  EXPECT_EQ(agent->counters().model_updates, 6);
}

TEST(LookAheadDynaAgentTest, BudgetBelowTheActionCountCoversTheFirstActions) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  TdAgentOptions options = GreedyOptions();
  options.planning.max_transitions = 2;
  std::unique_ptr<LookAheadDynaAgent> agent = *LookAheadDynaAgent::Create(
      options, PendulumQ(task), std::make_unique<ExactModel>(*ExactModel::Create(dynamics, task)),
      task);
  ASSERT_TRUE(agent->Start({2.0, 1.5}).ok());
  EXPECT_EQ(agent->counters().model_updates, 2);
  EXPECT_EQ(agent->last_planned(), 2);
}

}  // namespace
}  // namespace dynamem
