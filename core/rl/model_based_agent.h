// ModelBasedAgent: the shared part of Dyna, prioritized sweeping and Look-Ahead Dyna (thesis
// Chapter 4): a TdAgent that owns a Model, gives it every real transition (before planning, so
// the model that plans has seen the step just taken) and then hands the planning budget to the
// subclass. It also reports each (state, action) a model update is made for, the model-generated
// states of Figs. 4-6 and 4-13, and how many model transitions the last step planned. The
// transitions of LearnTransition reach the model too (without planning). The model is not part
// of SaveState's checkpoint: a host that restores one replays the real transitions it stored
// into mutable_model().
// Owns the model; borrows the task (it must outlive the agent). Not thread-safe.
#ifndef DYNAMEM_CORE_RL_MODEL_BASED_AGENT_H_
#define DYNAMEM_CORE_RL_MODEL_BASED_AGENT_H_

#include <functional>
#include <memory>
#include <utility>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "core/approx/q_function.h"
#include "core/rl/model.h"
#include "core/rl/planning_budget.h"
#include "core/rl/task.h"
#include "core/rl/td_agent.h"

namespace dynamem {

// Called with each (state, action) pair a model update is made for. Runs inside the agent's step:
// keep it cheap.
using ModelUpdateObserver = std::function<void(absl::Span<const double> state, int action)>;

class ModelBasedAgent : public TdAgent {
 public:
  const Model& model() const { return *model_; }
  // For a host to rebuild the model from stored transitions (Model::Observe) after
  // RestoreState; what the model learns this way is not learned by the value function.
  Model& mutable_model() { return *model_; }
  const Task& task() const { return *task_; }
  // Model transitions (accepted or discarded) the budget granted in the last Plan call: the
  // count the time budget of Section 2-3-3 allowed.
  int last_planned() const { return last_planned_; }
  void set_model_update_observer(ModelUpdateObserver observer) { observer_ = std::move(observer); }

 protected:
  ModelBasedAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q,
                  std::unique_ptr<Model> model, const Task& task);
  // CheckArguments plus a non-null model and a value function of the task's dimensions.
  static absl::Status CheckModelArguments(const TdAgentOptions& options, const QFunction* q,
                                          const Model* model, const Task& task);

  // The subclass' planning, after the model has observed the transition in `context`.
  virtual absl::Status PlanWithModel(const PlanContext& context, PlanningBudget& budget) = 0;

  // Tells the observer, if any, that a model update of (state, action) follows.
  void NotifyModelUpdate(absl::Span<const double> state, int action) {
    if (observer_) observer_(state, action);
  }

 private:
  absl::Status Plan(const PlanContext& context, PlanningBudget& budget) final;
  // Gives LearnTransition's transition to the model.
  absl::Status ObserveTransition(absl::Span<const double> state, int action, double reward,
                                 absl::Span<const double> next_state,
                                 Termination termination) final;

  std::unique_ptr<Model> model_;
  const Task* task_;  // borrowed
  ModelUpdateObserver observer_;
  int last_planned_ = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_MODEL_BASED_AGENT_H_
