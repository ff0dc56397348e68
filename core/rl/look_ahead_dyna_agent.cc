#include "core/rl/look_ahead_dyna_agent.h"

#include <utility>

namespace dynamem {

absl::StatusOr<std::unique_ptr<LookAheadDynaAgent>> LookAheadDynaAgent::Create(
    const TdAgentOptions& options, std::unique_ptr<QFunction> q, std::unique_ptr<Model> model,
    const Task& task) {
  if (absl::Status s = CheckModelArguments(options, q.get(), model.get(), task); !s.ok()) return s;
  return std::unique_ptr<LookAheadDynaAgent>(
      new LookAheadDynaAgent(options, std::move(q), std::move(model), task));
}

LookAheadDynaAgent::LookAheadDynaAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
                                       std::unique_ptr<Model> model, const Task& task)
    : ModelBasedAgent(options, std::move(q), std::move(model), task),
      next_(task.state_dim()),
      next_next_(task.state_dim()) {}

absl::Status LookAheadDynaAgent::PlanWithModel(const PlanContext& context, PlanningBudget& budget) {
  if (context.current_action < 0) return absl::OkStatus();
  // Line 6: s-hat' <- LLR(s, a).
  absl::StatusOr<ModelAnswer> first =
      model().Predict(context.current_state, context.current_action, absl::MakeSpan(next_));
  if (!first.ok()) return first.status();
  // A predicted goal state ends the trial: no action is taken from it, nothing to look ahead.
  if (first->accepted && first->terminal) return absl::OkStatus();
  // Lines 7-11, one budget unit per action.
  for (int b = 0; b < task().num_actions() && budget.Next(); ++b) {
    if (!first->accepted) {
      CountDiscarded();
      continue;
    }
    absl::StatusOr<ModelAnswer> answer = model().Predict(next_, b, absl::MakeSpan(next_next_));
    if (!answer.ok()) return answer.status();
    if (!answer->accepted) {
      CountDiscarded();
      continue;
    }
    NotifyModelUpdate(next_, b);
    ModelUpdate(next_, b, answer->reward, next_next_, answer->termination_probability);
  }
  return absl::OkStatus();
}

}  // namespace dynamem
