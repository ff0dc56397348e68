// DynaAgent: Dyna (thesis Algorithm 3, Section 2-3-3): after each real update, model transitions
// from (s, a) pairs drawn uniformly over the task's state space and action set until the budget
// (N_m = 3, or a time per step) is spent. Each model answer costs one unit of the budget; an
// answer the model declines (interval over the limit, or too few samples) is counted as discarded
// and not replaced (Section 4-3-1). With an ExactModel this is "Dyna with the exact model"
// (Fig. 4-8). Owns its value function and model, borrows the task. Not thread-safe.
#ifndef DYNAMEM_CORE_RL_DYNA_AGENT_H_
#define DYNAMEM_CORE_RL_DYNA_AGENT_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "core/approx/q_function.h"
#include "core/rl/model.h"
#include "core/rl/model_based_agent.h"
#include "core/rl/task.h"
#include "core/rl/td_agent.h"

namespace dynamem {

class DynaAgent final : public ModelBasedAgent {
 public:
  // INVALID_ARGUMENT on invalid options, a null QFunction or Model, or a QFunction that does not
  // fit the task.
  static absl::StatusOr<std::unique_ptr<DynaAgent>> Create(const TdAgentOptions& options,
                                                           std::unique_ptr<QFunction> q,
                                                           std::unique_ptr<Model> model,
                                                           const Task& task);

 private:
  DynaAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
            std::unique_ptr<Model> model, const Task& task);
  // Plans after real transitions only: N_m per real step (none at the start of a trial).
  absl::Status PlanWithModel(const PlanContext& context, PlanningBudget& budget) override;

  std::vector<double> state_;       // the random s
  std::vector<double> next_state_;  // the model's s'
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_DYNA_AGENT_H_
