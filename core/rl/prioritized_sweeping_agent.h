// PrioritizedSweepingAgent: prioritized sweeping (thesis Algorithm 4) with the lead-in pairs of
// Algorithm 5 (Section 4-3-2). After each real update of (s, a) with TD error delta, (s, a) goes
// into a SweepQueue with priority |delta|; then, while the budget lasts, the highest pair (s, a)
// is popped, the model gives one lead-in candidate (s-bar, a-bar) per action, and each accepted
// one is updated towards r-bar + gamma Q(s, a) (the popped pair's value, as Algorithm 4 line 12
// reads) and pushed with its own |delta|.
//
// One unit of the budget (one "model transition", N_m = 3) is one lead-in candidate, accepted or
// discarded: a discarded candidate is counted and not replaced. So a real step makes at most N_m
// model updates and Table 4-2's model-to-real ratio is at most 1:N_m (the thesis' 1:3); with the
// pendulum's three actions N_m = 3 sweeps exactly one popped pair per step. Candidates of the
// last popped pair beyond the budget are not used.
// The queue is part of the agent's checkpoints (SaveState), so a restored agent sweeps exactly
// as the saved one would have; LearnTransition's pairs are not queued (that would be planning).
// Owns its value function, model and queue; borrows the task. Not thread-safe.
#ifndef DYNAMEM_CORE_RL_PRIORITIZED_SWEEPING_AGENT_H_
#define DYNAMEM_CORE_RL_PRIORITIZED_SWEEPING_AGENT_H_

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "absl/functional/any_invocable.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/approx/q_function.h"
#include "core/rl/model.h"
#include "core/rl/model_based_agent.h"
#include "core/rl/sweep_queue.h"
#include "core/rl/task.h"
#include "core/rl/td_agent.h"

namespace dynamem {

struct PrioritizedSweepingOptions {
  // Bound on the queue, pairs; the lowest priority is dropped beyond it. The thesis gives none;
  // default 1000, about 330 real steps of pushes (one real pair and up to N_m lead-ins per step
  // against one pop), older low-priority pairs being of little use. >= 1.
  size_t queue_capacity = 1000;
  // A pair enters the queue only when |delta| > min_priority (Queue-Dyna's threshold, Section
  // 2-3-3). Default 0: every pair that changed a value. >= 0.
  double min_priority = 0.0;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class PrioritizedSweepingAgent final : public ModelBasedAgent {
 public:
  // INVALID_ARGUMENT on invalid options, a null QFunction or Model, or a QFunction that does not
  // fit the task.
  static absl::StatusOr<std::unique_ptr<PrioritizedSweepingAgent>> Create(
      const TdAgentOptions& options, const PrioritizedSweepingOptions& ps_options,
      std::unique_ptr<QFunction> q, std::unique_ptr<Model> model, const Task& task);

  const SweepQueue& queue() const { return queue_; }

 private:
  PrioritizedSweepingAgent(const TdAgentOptions& options,
                           const PrioritizedSweepingOptions& ps_options,
                           std::unique_ptr<QFunction> q, std::unique_ptr<Model> model,
                           const Task& task);
  // Sweeps after real transitions only (none at the start of a trial).
  absl::Status PlanWithModel(const PlanContext& context, PlanningBudget& budget) override;
  // The queue (SweepQueue::Save); restoring needs the pairs to fit the task and
  // ps_options.queue_capacity.
  void SavePlanningState(std::string* out) const override;
  absl::StatusOr<absl::AnyInvocable<void()>> ParsePlanningState(absl::string_view bytes) override;
  void Insert(absl::Span<const double> state, int action, double delta);

  PrioritizedSweepingOptions ps_options_;
  SweepQueue queue_;
  SweepEntry popped_;
  std::vector<ModelLeadIn> lead_ins_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_PRIORITIZED_SWEEPING_AGENT_H_
