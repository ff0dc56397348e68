#include "core/rl/dyna_agent.h"

#include <random>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::Status DynaOptions::Validate() const {
  if (!(perturbation >= 0.0 && perturbation <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("DynaOptions.perturbation must be in [0, 1], got ", perturbation));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<DynaAgent>> DynaAgent::Create(const TdAgentOptions& options,
                                                             std::unique_ptr<QFunction> q,
                                                             std::unique_ptr<Model> model,
                                                             const Task& task,
                                                             const DynaOptions& dyna) {
  if (absl::Status s = CheckModelArguments(options, q.get(), model.get(), task); !s.ok()) return s;
  if (absl::Status s = dyna.Validate(); !s.ok()) return s;
  return std::unique_ptr<DynaAgent>(
      new DynaAgent(options, std::move(q), std::move(model), task, dyna));
}

DynaAgent::DynaAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
                     std::unique_ptr<Model> model, const Task& task, const DynaOptions& dyna)
    : ModelBasedAgent(options, std::move(q), std::move(model), task),
      dyna_(dyna),
      state_(task.state_dim()),
      next_state_(task.state_dim()) {}

absl::Status DynaAgent::PlanWithModel(const PlanContext& context, PlanningBudget& budget) {
  if (!context.has_transition) return absl::OkStatus();
  std::uniform_int_distribution<int> random_action(0, task().num_actions() - 1);
  while (budget.Next()) {
    DrawState();
    const int action = random_action(rng());
    absl::StatusOr<ModelAnswer> answer =
        model().Predict(state_, action, absl::MakeSpan(next_state_));
    if (!answer.ok()) return answer.status();
    if (!answer->accepted) {
      CountDiscarded();
      continue;
    }
    NotifyModelUpdate(state_, action);
    ModelUpdate(state_, action, answer->reward, next_state_, answer->termination_probability);
  }
  return absl::OkStatus();
}

void DynaAgent::DrawState() {
  const StateSpace& space = task().state_space();
  if (dyna_.start == PlanningStart::kUniform ||
      !model().SampleVisitedState(rng(), absl::MakeSpan(state_))) {
    SampleUniformState(space, rng(), absl::MakeSpan(state_));
    return;
  }
  if (dyna_.perturbation == 0.0) return;
  std::normal_distribution<double> noise(0.0, dyna_.perturbation);
  for (int d = 0; d < space.dim(); ++d) {
    state_[d] = space.Wrap(d, state_[d] + noise(rng()) * (space.upper[d] - space.lower[d]));
  }
}

}  // namespace dynamem
