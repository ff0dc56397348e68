// PrioritizedSweepingAgent: prioritized sweeping (thesis Algorithm 4) with the lead-in pairs of
// Algorithm 5 (Section 4-3-2). After each real update of (s, a) with TD error delta, (s, a) goes
// into a SweepQueue with priority |delta|; then, while the budget lasts, the highest pair (s, a)
// is popped, the model gives one lead-in candidate (s-bar, a-bar) per action, and each accepted
// one is updated towards r-bar + gamma Q(s, a') and pushed with its own |delta|. By default a'
// is the policy's action at s, as in every other update of the agent (SARSA, which the thesis
// uses throughout Chapter 4); Algorithm 4 line 12 read literally bootstraps with the popped
// pair's own action instead (LeadInBootstrap::kPoppedPair, see there for why that is not the
// default).
//
// One unit of the budget (one "model transition", N_m = 3) is one lead-in candidate, accepted or
// discarded: a discarded candidate is counted and not replaced. So a real step makes at most N_m
// model updates and Table 4-2's model-to-real ratio is at most 1:N_m (the thesis' 1:3); with the
// pendulum's three actions N_m = 3 sweeps exactly one popped pair per step. Candidates of the
// last popped pair beyond the budget are not used. The queue is emptied only when the agent is
// built (Algorithm 4 line 1), not per trial.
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

// The value a lead-in (s-bar, a-bar) of a popped pair (s, a) bootstraps on.
enum class LeadInBootstrap {
  // Q(s, a'), a' drawn at s by the agent's policy at the trial's epsilon (TdAgent::BootstrapValue;
  // max_b Q(s, b) under TdRule::kQLearning): the update rule of the agent's real and other model
  // updates. Default.
  kPolicy,
  // Q(s, a) of the popped pair, Algorithm 4 line 12 as printed. For the real pair a is the action
  // the policy took at s, so this is the same SARSA update; but a popped lead-in pair carries
  // each of the actions, and its lead-ins then learn the value of whatever action that is as if
  // the policy took it. On the pendulum at the tile limit 64 % of the popped pairs carry a
  // non-greedy action, and the value they pass on lies on average 128 below the greedy one,
  // against a mean target error of 22 from the LLR lead-ins; PS then learns slower than Dyna
  // and some runs lose the swing-up (docs/results-learning.md).
  kPoppedPair,
};

// The command-line names "policy" and "popped-pair"; INVALID_ARGUMENT listing them otherwise.
absl::StatusOr<LeadInBootstrap> ParseLeadInBootstrap(absl::string_view name);
absl::string_view LeadInBootstrapName(LeadInBootstrap bootstrap);

struct PrioritizedSweepingOptions {
  // Bound on the queue, pairs; the lowest priority is dropped beyond it. The thesis gives none;
  // default 1000, about 330 real steps of pushes (one real pair and up to N_m lead-ins per step
  // against one pop), older low-priority pairs being of little use. >= 1.
  size_t queue_capacity = 1000;
  // A pair enters the queue only when |delta| > min_priority (Queue-Dyna's threshold, Section
  // 2-3-3). Default 0: every pair that changed a value. >= 0.
  double min_priority = 0.0;
  // What the lead-ins of a popped pair bootstrap on. Default kPolicy.
  LeadInBootstrap bootstrap = LeadInBootstrap::kPolicy;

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
  // The value the lead-ins of popped_ bootstrap on (ps_options_.bootstrap).
  double Bootstrap();

  PrioritizedSweepingOptions ps_options_;
  SweepQueue queue_;
  SweepEntry popped_;
  std::vector<ModelLeadIn> lead_ins_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_PRIORITIZED_SWEEPING_AGENT_H_
