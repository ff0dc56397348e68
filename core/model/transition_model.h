// TransitionModel: the learned model of model-learning RL over stored transitions (s, a, r, s').
// The forward model (s, a) -> (s', r) generates experience for Dyna; the inverse lead-in mapping
// (s', a) -> s of thesis Section 4-3-2 answers Algorithm 5 (the states that lead to a target
// state under each discrete action) for prioritized sweeping. Both are LLR models over their own
// Memory; every transition is added to both under the same id, so FIFO eviction keeps them equal.
//
// Ownership: owns both memories and both models. Thread safety: thread-compatible; the const
// predictions may run concurrently, AddTransition, DeferIndexing and IndexDeferred need
// exclusive access (IndexDeferred indexes the two memories on two threads).
#ifndef DYNAMEM_CORE_MODEL_TRANSITION_MODEL_H_
#define DYNAMEM_CORE_MODEL_TRANSITION_MODEL_H_

#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/memory/memory.h"
#include "core/memory/metric.h"
#include "core/model/llr_model.h"

namespace dynamem {

struct TransitionModelOptions {
  int state_dim = 0;   // required, [1, 4096]
  int action_dim = 0;  // required, [1, 4096]
  // Distance over the inputs [s, a] (forward) and [s', a] (inverse). Default: the 1-norm.
  Norm norm = Norm::kL1;
  // Scale factors of the state part (s or s'); empty means 1 per dimension.
  std::vector<double> state_scales;
  // Scale factors of the action part; empty means unscaled (1 per dimension).
  std::vector<double> action_scales;
  // Period of each state dimension (0 = not periodic, e.g. 2 pi for an angle); empty means none.
  // A periodic state wraps in distances and is predicted as a periodic output whose reference
  // is the same state dimension of the input (s_i for s'_i forward, s'_i for s_i inverse).
  std::vector<double> state_periods;
  // Maximum number of stored transitions (FIFO eviction); 0 means unbounded.
  size_t capacity = 0;
  SearchStrategy search = SearchStrategy::kAuto;
  // LLR options of the forward model, outputs [s', r]: interval_limit has 0 or state_dim + 1
  // entries. periodic_outputs must be empty: they follow from state_periods.
  LlrOptions forward;
  // LLR options of the lead-in model, outputs [s]. An empty interval_limit takes the forward
  // model's limits of the state dimensions, since Algorithm 5 holds a lead-in state to the same
  // per-dimension limit as a predicted next state. periodic_outputs must be empty.
  LlrOptions inverse;
  // True (default): keep the inverse memory and answer LeadIns. False: forward predictions only
  // (what Dyna and Look-Ahead Dyna use), with half the memory and insert work; LeadIns is then
  // FAILED_PRECONDITION.
  bool lead_ins = true;

  // Checks every field; the message names the field and its allowed range.
  absl::Status Validate() const;
};

// One candidate of Algorithm 5: the state predicted to lead to the target under `action`.
struct LeadIn {
  std::vector<double> action;
  // The lead-in state s-bar: mean, interval per state dimension and the verdict against the
  // limit; a lead-in counts only when accepted.
  Prediction state;
};

class TransitionModel {
 public:
  static absl::StatusOr<std::unique_ptr<TransitionModel>> Create(
      const TransitionModelOptions& options);
  TransitionModel(const TransitionModel&) = delete;
  TransitionModel& operator=(const TransitionModel&) = delete;

  // Stores the transition (state, action) -> (next_state, reward) in both memories and returns
  // its id; ids of evicted transitions are appended to `evicted` when given. INVALID_ARGUMENT
  // (naming the field) on a wrong length or a non-finite value, in which case nothing is stored.
  absl::StatusOr<SampleId> AddTransition(absl::Span<const double> state,
                                         absl::Span<const double> action, double reward,
                                         absl::Span<const double> next_state,
                                         std::vector<SampleId>* evicted = nullptr);

  // Bulk loading of both memories (Memory::DeferIndexing): transitions added until
  // IndexDeferred are stored, numbered and evicted as always; IndexDeferred indexes them all
  // (Memory::IndexDeferred). Predictions in between are exact (linear scans).
  void DeferIndexing();
  void IndexDeferred();

  // The forward prediction over [s', r] (state_dim + 1 outputs, the reward last).
  absl::StatusOr<Prediction> PredictNext(absl::Span<const double> state,
                                         absl::Span<const double> action) const;

  // Algorithm 5: for each candidate action a, the lead-in state s-bar with (s-bar, a) -> target,
  // in the order of `actions`. INVALID_ARGUMENT on a wrong length or non-finite value,
  // FAILED_PRECONDITION without lead-ins (TransitionModelOptions::lead_ins).
  absl::StatusOr<std::vector<LeadIn>> LeadIns(absl::Span<const double> target_state,
                                              absl::Span<const std::vector<double>> actions) const;

  size_t size() const { return forward_memory_->size(); }
  const TransitionModelOptions& options() const { return options_; }
  const Memory& forward_memory() const { return *forward_memory_; }
  const LlrModel& forward_model() const { return forward_model_; }
  // The lead-in side; precondition has_lead_ins().
  bool has_lead_ins() const { return inverse_memory_ != nullptr; }
  const Memory& inverse_memory() const { return *inverse_memory_; }
  const LlrModel& inverse_model() const { return *inverse_model_; }
  // FAILED_PRECONDITION naming the option when there are no lead-ins; `caller` prefixes it.
  absl::Status CheckLeadIns(absl::string_view caller) const;

 private:
  TransitionModel(const TransitionModelOptions& options, std::unique_ptr<Memory> forward_memory,
                  std::unique_ptr<Memory> inverse_memory, LlrModel forward_model,
                  std::optional<LlrModel> inverse_model);
  // [first, second] as one input vector.
  static absl::InlinedVector<double, 32> Concat(absl::Span<const double> first,
                                                absl::Span<const double> second);

  TransitionModelOptions options_;
  std::unique_ptr<Memory> forward_memory_;
  std::unique_ptr<Memory> inverse_memory_;  // null without lead-ins
  LlrModel forward_model_;                  // borrows *forward_memory_
  std::optional<LlrModel> inverse_model_;   // borrows *inverse_memory_; empty without lead-ins
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MODEL_TRANSITION_MODEL_H_
