#include "core/rl/prioritized_sweeping_agent.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/checkpoint_codec.h"

namespace dynamem {

absl::StatusOr<LeadInBootstrap> ParseLeadInBootstrap(absl::string_view name) {
  for (LeadInBootstrap b : {LeadInBootstrap::kPolicy, LeadInBootstrap::kPoppedPair}) {
    if (name == LeadInBootstrapName(b)) return b;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("lead-in bootstrap must be one of policy, popped-pair; got '", name, "'"));
}

absl::string_view LeadInBootstrapName(LeadInBootstrap bootstrap) {
  return bootstrap == LeadInBootstrap::kPolicy ? "policy" : "popped-pair";
}

absl::Status PrioritizedSweepingOptions::Validate() const {
  if (queue_capacity < 1) {
    return absl::InvalidArgumentError("PrioritizedSweepingOptions.queue_capacity must be >= 1");
  }
  if (!(min_priority >= 0.0 && std::isfinite(min_priority))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "PrioritizedSweepingOptions.min_priority must be finite and >= 0, got ", min_priority));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<PrioritizedSweepingAgent>> PrioritizedSweepingAgent::Create(
    const TdAgentOptions& options, const PrioritizedSweepingOptions& ps_options,
    std::unique_ptr<QFunction> q, std::unique_ptr<Model> model, const Task& task) {
  if (absl::Status s = CheckModelArguments(options, q.get(), model.get(), task); !s.ok()) return s;
  if (!model->answers_lead_ins()) {
    return absl::InvalidArgumentError(
        "PrioritizedSweepingAgent: the model answers no lead-ins (a LearnedModel needs "
        "LearnedModelOptions::lead_ins = true)");
  }
  if (absl::Status s = ps_options.Validate(); !s.ok()) return s;
  return std::unique_ptr<PrioritizedSweepingAgent>(
      new PrioritizedSweepingAgent(options, ps_options, std::move(q), std::move(model), task));
}

PrioritizedSweepingAgent::PrioritizedSweepingAgent(const TdAgentOptions& options,
                                                   const PrioritizedSweepingOptions& ps_options,
                                                   std::unique_ptr<QFunction> q,
                                                   std::unique_ptr<Model> model, const Task& task)
    : ModelBasedAgent(options, std::move(q), std::move(model), task),
      ps_options_(ps_options),
      queue_(ps_options.queue_capacity) {}

void PrioritizedSweepingAgent::Insert(absl::Span<const double> state, int action, double delta) {
  const double priority = std::abs(delta);
  // The queue holds finite pairs only (its checkpoint's restore refuses others).
  if (!(priority > ps_options_.min_priority) || !std::isfinite(priority)) return;
  for (double x : state) {
    if (!std::isfinite(x)) return;
  }
  queue_.Push(state, action, priority);
}

double PrioritizedSweepingAgent::Bootstrap() {
  return ps_options_.bootstrap == LeadInBootstrap::kPolicy ? BootstrapValue(popped_.state)
                                                           : ValueOf(popped_.state, popped_.action);
}

absl::Status PrioritizedSweepingAgent::PlanWithModel(const PlanContext& context,
                                                     PlanningBudget& budget) {
  if (!context.has_transition) return absl::OkStatus();
  Insert(context.state, context.action, context.delta);
  bool budget_left = true;
  // The unit of a popped pair's first candidate is taken before popping, so that an exhausted
  // budget leaves the queue as it is.
  while (budget_left && !queue_.empty() && budget.Next()) {
    queue_.Pop(&popped_);
    if (absl::Status s = model().LeadIns(popped_.state, &lead_ins_); !s.ok()) return s;
    // A popped goal state is not bootstrapped: reaching it ends the trial; one the model learned
    // to end trials is bootstrapped in proportion (ModelLeadIn::termination_probability).
    const bool terminal = task().IsTerminal(popped_.state);
    for (size_t i = 0; i < lead_ins_.size(); ++i) {
      if (i > 0 && !budget.Next()) {
        budget_left = false;
        break;
      }
      const ModelLeadIn& lead_in = lead_ins_[i];
      if (!lead_in.accepted) {
        CountDiscarded();
        continue;
      }
      // The bootstrap value is read afresh for each lead-in: an earlier lead-in's update may
      // have moved it through shared tiles.
      // Without a termination probability the expression is the thesis' agent's, kept as it
      // was so that its results stay the same to the bit (a compiler may fuse multiply and add).
      const double p = lead_in.termination_probability;
      const double target =
          p == 0.0 ? lead_in.reward + (terminal ? 0.0 : options().gamma * Bootstrap())
                   : lead_in.reward +
                         (terminal || p >= 1.0 ? 0.0 : (1.0 - p) * options().gamma * Bootstrap());
      NotifyModelUpdate(lead_in.state, lead_in.action);
      const double delta = ModelUpdateTowards(lead_in.state, lead_in.action, target);
      Insert(lead_in.state, lead_in.action, delta);
    }
  }
  return absl::OkStatus();
}

void PrioritizedSweepingAgent::SavePlanningState(std::string* out) const {
  CheckpointWriter writer(out);
  queue_.Save(writer);
}

absl::StatusOr<absl::AnyInvocable<void()>> PrioritizedSweepingAgent::ParsePlanningState(
    absl::string_view bytes) {
  if (bytes.empty()) {
    return absl::InvalidArgumentError(
        "PrioritizedSweepingAgent::RestoreState: the checkpoint holds no sweep queue (saved by "
        "another kind of agent)");
  }
  CheckpointReader in(bytes);
  absl::StatusOr<SweepQueue> queue =
      SweepQueue::Restore(in, ps_options_.queue_capacity, task().state_dim(), task().num_actions());
  if (!queue.ok()) return queue.status();
  if (absl::Status s = in.ExpectEnd("the sweep queue"); !s.ok()) return s;
  return absl::AnyInvocable<void()>(
      [this, restored = *std::move(queue)]() mutable { queue_ = std::move(restored); });
}

}  // namespace dynamem
