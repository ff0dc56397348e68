// DynaAgent: Dyna (thesis Algorithm 3, Section 2-3-3): after each real update, model transitions
// from (s, a) pairs until the budget (N_m = 3, or a time per step) is spent: s uniform over the
// task's state space (the thesis) or a visited state (DynaOptions::start), a uniform over the
// action set. Each model answer costs one unit of the budget; an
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

enum class PlanningStart {
  // Uniform over the task's state space (thesis Algorithm 3): most such states are never
  // visited on a task of more than two dimensions, and the model's answers there are poor.
  kUniform,
  // A state the system visited (Model::SampleVisitedState), plus Gaussian noise; uniform when
  // the model keeps no visited states (an exact model, an empty memory).
  kVisited,
};

struct DynaOptions {
  // Where planning starts. Default kUniform (the thesis; the pendulum's results).
  PlanningStart start = PlanningStart::kUniform;
  // kVisited: the noise added to each dimension, its standard deviation a fraction of the state
  // space's extent there (periodic dimensions wrap). Default 0: the visited state itself.
  // In [0, 1].
  double perturbation = 0.0;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class DynaAgent final : public ModelBasedAgent {
 public:
  // INVALID_ARGUMENT on invalid options, a null QFunction or Model, or a QFunction that does not
  // fit the task.
  static absl::StatusOr<std::unique_ptr<DynaAgent>> Create(const TdAgentOptions& options,
                                                           std::unique_ptr<QFunction> q,
                                                           std::unique_ptr<Model> model,
                                                           const Task& task,
                                                           const DynaOptions& dyna = {});

 private:
  DynaAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
            std::unique_ptr<Model> model, const Task& task, const DynaOptions& dyna);
  // The planning state into state_, as dyna_.start says.
  void DrawState();
  // Plans after real transitions only: N_m per real step (none at the start of a trial).
  absl::Status PlanWithModel(const PlanContext& context, PlanningBudget& budget) override;

  DynaOptions dyna_;
  std::vector<double> state_;       // the random s
  std::vector<double> next_state_;  // the model's s'
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_DYNA_AGENT_H_
