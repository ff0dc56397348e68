#include "core/rl/exact_model.h"

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/util/validate.h"

namespace dynamem {

absl::StatusOr<ExactModel> ExactModel::Create(const Dynamics& dynamics, const Task& task) {
  if (dynamics.state_dim() != task.state_dim() || dynamics.action_dim() != task.action_dim()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ExactModel: dynamics has state_dim ", dynamics.state_dim(), " and action_dim ",
        dynamics.action_dim(), ", task has ", task.state_dim(), " and ", task.action_dim()));
  }
  return ExactModel(dynamics, task);
}

absl::Status ExactModel::CheckAction(int action) const {
  if (action >= 0 && action < task_->num_actions()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat("ExactModel: action must be in [0, ", task_->num_actions(), "), got ", action));
}

absl::Status ExactModel::Observe(absl::Span<const double> state, int action, double reward,
                                 absl::Span<const double> next_state, Termination termination) {
  if (absl::Status s = CheckFiniteVector(state, task_->state_dim(), "ExactModel::Observe state");
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          CheckFiniteVector(next_state, task_->state_dim(), "ExactModel::Observe next_state");
      !s.ok()) {
    return s;
  }
  return CheckAction(action);
}

absl::StatusOr<ModelAnswer> ExactModel::Predict(absl::Span<const double> state, int action,
                                                absl::Span<double> next_state) const {
  if (absl::Status s = CheckAction(action); !s.ok()) return s;
  if (static_cast<int>(state.size()) != task_->state_dim() ||
      static_cast<int>(next_state.size()) != task_->state_dim()) {
    return absl::InvalidArgumentError(
        absl::StrCat("ExactModel::Predict: state and next_state need ", task_->state_dim(),
                     " entries, got ", state.size(), " and ", next_state.size()));
  }
  if (absl::Status s = dynamics_->Step(state, task_->action(action), next_state); !s.ok()) {
    return s;
  }
  ModelAnswer answer;
  answer.accepted = true;
  answer.reward = task_->Reward(state, action, next_state);
  answer.terminal = task_->IsTerminal(next_state);
  answer.termination_probability = answer.terminal ? 1.0 : 0.0;
  return answer;
}

bool ExactModel::Reaches(absl::Span<const double> reached, absl::Span<const double> target) const {
  const StateSpace& space = task_->state_space();
  for (int d = 0; d < space.dim(); ++d) {
    const double extent = space.upper[d] - space.lower[d];
    double miss = reached[d] - target[d];
    if (space.is_periodic(d)) miss = std::remainder(miss, extent);
    if (std::fabs(miss) > kLeadInTolerance * extent) return false;
  }
  return true;
}

absl::Status ExactModel::LeadIns(absl::Span<const double> target,
                                 std::vector<ModelLeadIn>* lead_ins) const {
  if (absl::Status s = CheckFiniteVector(target, task_->state_dim(), "ExactModel::LeadIns target");
      !s.ok()) {
    return s;
  }
  lead_ins->resize(task_->num_actions());
  std::vector<double> reached(task_->state_dim());
  for (int a = 0; a < task_->num_actions(); ++a) {
    ModelLeadIn& lead_in = (*lead_ins)[a];
    lead_in.action = a;
    lead_in.state.resize(task_->state_dim());
    if (absl::Status s =
            dynamics_->StepBackward(target, task_->action(a), absl::MakeSpan(lead_in.state));
        !s.ok()) {
      return s;
    }
    if (absl::Status s = dynamics_->Step(lead_in.state, task_->action(a), absl::MakeSpan(reached));
        !s.ok()) {
      return s;
    }
    lead_in.accepted = Reaches(reached, target);
    lead_in.reward = task_->Reward(lead_in.state, a, target);
  }
  return absl::OkStatus();
}

}  // namespace dynamem
