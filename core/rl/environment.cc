#include "core/rl/environment.h"

#include <utility>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::StatusOr<SimulatedEnvironment> SimulatedEnvironment::Create(const Dynamics& dynamics,
                                                                  const Task& task) {
  if (dynamics.state_dim() != task.state_dim() || dynamics.action_dim() != task.action_dim()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "SimulatedEnvironment: dynamics has state_dim ", dynamics.state_dim(), " and action_dim ",
        dynamics.action_dim(), ", task has ", task.state_dim(), " and ", task.action_dim()));
  }
  return SimulatedEnvironment(dynamics, task);
}

SimulatedEnvironment::SimulatedEnvironment(const Dynamics& dynamics, const Task& task)
    : dynamics_(&dynamics),
      task_(&task),
      state_(task.state_dim(), 0.0),
      next_(task.state_dim(), 0.0) {}

absl::Status SimulatedEnvironment::Reset(std::mt19937_64& rng) {
  task_->Start(rng, absl::MakeSpan(state_));
  steps_ = 0;
  running_ = true;
  return absl::OkStatus();
}

absl::StatusOr<StepOutcome> SimulatedEnvironment::Step(int action) {
  if (!running_) {
    return absl::FailedPreconditionError(
        "SimulatedEnvironment::Step: no trial running (call Reset first; a trial ends on "
        "reaching the goal or the step limit)");
  }
  if (action < 0 || action >= task_->num_actions()) {
    return absl::InvalidArgumentError(
        absl::StrCat("SimulatedEnvironment::Step: action must be in [0, ", task_->num_actions(),
                     "), got ", action));
  }
  if (absl::Status s = dynamics_->Step(state_, task_->action(action), absl::MakeSpan(next_));
      !s.ok()) {
    return s;
  }
  StepOutcome outcome;
  outcome.reward = task_->Reward(state_, action, next_);
  std::swap(state_, next_);
  ++steps_;
  // Reaching the goal on the last allowed step counts as reaching it.
  outcome.terminal = task_->IsTerminal(state_);
  outcome.truncated = !outcome.terminal && steps_ >= task_->max_steps();
  running_ = !outcome.ended();
  return outcome;
}

}  // namespace dynamem
