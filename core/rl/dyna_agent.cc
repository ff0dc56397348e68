#include "core/rl/dyna_agent.h"

#include <random>
#include <utility>

namespace dynamem {

absl::StatusOr<std::unique_ptr<DynaAgent>> DynaAgent::Create(const TdAgentOptions& options,
                                                             std::unique_ptr<QFunction> q,
                                                             std::unique_ptr<Model> model,
                                                             const Task& task) {
  if (absl::Status s = CheckModelArguments(options, q.get(), model.get(), task); !s.ok()) return s;
  return std::unique_ptr<DynaAgent>(new DynaAgent(options, std::move(q), std::move(model), task));
}

DynaAgent::DynaAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
                     std::unique_ptr<Model> model, const Task& task)
    : ModelBasedAgent(options, std::move(q), std::move(model), task),
      state_(task.state_dim()),
      next_state_(task.state_dim()) {}

absl::Status DynaAgent::PlanWithModel(const PlanContext& context, PlanningBudget& budget) {
  if (!context.has_transition) return absl::OkStatus();
  std::uniform_int_distribution<int> random_action(0, task().num_actions() - 1);
  while (budget.Next()) {
    SampleUniformState(task().state_space(), rng(), absl::MakeSpan(state_));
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

}  // namespace dynamem
