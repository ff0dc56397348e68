// LookAheadDynaAgent: Look-Ahead Dyna (thesis Algorithm 6, Section 4-4-4): from the state s the
// system is in and the action a being applied, the model estimates s-hat' = Model(s, a), then for
// each action b predicts (s-hat'', r) = Model(s-hat', b) and updates Q(s-hat', b) towards
// r + gamma Q(s-hat'', b'), b' from the policy at s-hat'' (SARSA). Algorithm 6 line 10 writes
// Q(s', a); s' is not known yet, so the update is of the estimate s-hat', the state whose value
// line 9's delta measures.
//
// Where it hooks in: the TdAgent calls Plan after the real update of step t with the state
// s_{t+1} reached and the action a_{t+1} chosen there (and at Start with s_0, a_0). The look-ahead
// from (s_{t+1}, a_{t+1}) there is lines 6-11 of iteration t+1, done before that iteration's real
// update (lines 12-14, in the next Step), so updates happen in Algorithm 6's order: look-ahead
// t, real update t, look-ahead t+1, ... The model has observed every transition up to s_{t+1}.
// The last transition of a trial has no next action and plans nothing.
//
// Budget: one unit per look-ahead transition (one per action, in action order): N_m = 3 covers
// the pendulum's three actions, a smaller budget covers the first actions only. Estimating
// s-hat' is not a unit; when the model declines it, each look-ahead transition the budget grants
// is counted as discarded, so the discarded share compares with Dyna's.
// Owns its value function and model, borrows the task. Not thread-safe.
#ifndef DYNAMEM_CORE_RL_LOOK_AHEAD_DYNA_AGENT_H_
#define DYNAMEM_CORE_RL_LOOK_AHEAD_DYNA_AGENT_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "core/approx/q_function.h"
#include "core/rl/model.h"
#include "core/rl/model_based_agent.h"
#include "core/rl/task.h"
#include "core/rl/td_agent.h"

namespace dynamem {

class LookAheadDynaAgent final : public ModelBasedAgent {
 public:
  // INVALID_ARGUMENT on invalid options, a null QFunction or Model, or a QFunction that does not
  // fit the task.
  static absl::StatusOr<std::unique_ptr<LookAheadDynaAgent>> Create(const TdAgentOptions& options,
                                                                    std::unique_ptr<QFunction> q,
                                                                    std::unique_ptr<Model> model,
                                                                    const Task& task);

 private:
  LookAheadDynaAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
                     std::unique_ptr<Model> model, const Task& task);
  absl::Status PlanWithModel(const PlanContext& context, PlanningBudget& budget) override;

  std::vector<double> next_;       // s-hat'
  std::vector<double> next_next_;  // s-hat''
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_LOOK_AHEAD_DYNA_AGENT_H_
