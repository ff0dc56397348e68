#include "core/rl/model_based_agent.h"

#include "absl/strings/str_cat.h"

namespace dynamem {

ModelBasedAgent::ModelBasedAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
                                 std::unique_ptr<Model> model, const Task& task)
    : TdAgent(options, std::move(q)), model_(std::move(model)), task_(&task) {}

absl::Status ModelBasedAgent::CheckModelArguments(const TdAgentOptions& options, const QFunction* q,
                                                  const Model* model, const Task& task) {
  if (absl::Status s = CheckArguments(options, q); !s.ok()) return s;
  if (model == nullptr) {
    return absl::InvalidArgumentError("ModelBasedAgent: the Model must not be null");
  }
  if (q->state_dim() != task.state_dim() || q->num_actions() != task.num_actions()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ModelBasedAgent: the QFunction has state_dim ", q->state_dim(), " and num_actions ",
        q->num_actions(), ", the task ", task.state_dim(), " and ", task.num_actions()));
  }
  return absl::OkStatus();
}

absl::Status ModelBasedAgent::Plan(const PlanContext& context, PlanningBudget& budget) {
  if (context.has_transition) {
    if (absl::Status s = model_->Observe(context.state, context.action, context.reward,
                                         context.next_state, context.termination);
        !s.ok()) {
      return s;
    }
  }
  absl::Status status = PlanWithModel(context, budget);
  last_planned_ = budget.used();
  return status;
}

absl::Status ModelBasedAgent::ObserveTransition(absl::Span<const double> state, int action,
                                                double reward, absl::Span<const double> next_state,
                                                Termination termination) {
  return model_->Observe(state, action, reward, next_state, termination);
}

}  // namespace dynamem
