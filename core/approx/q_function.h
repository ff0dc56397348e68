// QFunction: the action-value function Q(s, a) over a continuous state and a discrete action set,
// the representation half of value-function approximation. A state is encoded once (its active
// features, computed by a Projector) and the encoding is reused for the values of every action
// and for the update, so an agent projects each state once per step. The learned weights can be
// saved as bytes and restored into a function built the same way (agent checkpoints). Not
// thread-safe: Update and RestoreWeights mutate; the const methods may run concurrently with each
// other.
#ifndef DYNAMEM_CORE_APPROX_Q_FUNCTION_H_
#define DYNAMEM_CORE_APPROX_Q_FUNCTION_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace dynamem {

// A state's active feature indices; reuse one object across steps to avoid allocation.
using Features = std::vector<uint32_t>;

class QFunction {
 public:
  virtual ~QFunction() = default;

  virtual int state_dim() const = 0;
  virtual int num_actions() const = 0;

  // Encodes `state` (state_dim finite values, asserted) into `features`.
  virtual void Encode(absl::Span<const double> state, Features* features) const = 0;
  // Q(s, action) for the state encoded in `features`.
  virtual double Value(const Features& features, int action) const = 0;
  // Q(s, a) for every action into `values` (num_actions entries).
  virtual void Values(const Features& features, absl::Span<double> values) const = 0;
  // The TD update towards `target`: delta = target - Q(s, action) and Q(s, action) moves by
  // alpha * delta. Returns delta (prioritized sweeping queues on |delta|). The weights and the
  // values stay finite: an update that would overflow one (huge finite rewards, a diverging
  // planner) is not made, and counted in refused_updates.
  virtual double Update(const Features& features, int action, double target, double alpha) = 0;
  // Updates refused so far because a weight would not have stayed finite.
  virtual int64_t refused_updates() const { return 0; }

  // Appends the learned weights, with the sizes they fit, to `*out`, in the exact encoding of
  // core/util/checkpoint_codec.h. The structure (the projector, the action set) is not saved:
  // it is the constructor's.
  virtual void SaveWeights(std::string* out) const = 0;
  // How many bytes SaveWeights appends (a host reserves them, so that the weights are encoded
  // once, without the doubling of a growing string).
  virtual size_t SavedWeightsSize() const = 0;
  // Replaces the weights with those SaveWeights wrote. INVALID_ARGUMENT when they were saved by
  // a function of another kind or other sizes, DATA_LOSS when the bytes are truncated or
  // malformed; on error the function is unchanged.
  virtual absl::Status RestoreWeights(absl::string_view bytes) = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_APPROX_Q_FUNCTION_H_
