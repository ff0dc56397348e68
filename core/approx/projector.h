// Projector: maps a continuous state to the indices of its active binary features (for tile
// coding: one tile per tiling), the "state -> features" half of a value function; the
// representation that turns features into values is a QFunction (core/approx/q_function.h).
// Implementations are immutable after construction: Project is const and thread-safe.
#ifndef DYNAMEM_CORE_APPROX_PROJECTOR_H_
#define DYNAMEM_CORE_APPROX_PROJECTOR_H_

#include <cstdint>

#include "absl/types/span.h"

namespace dynamem {

class Projector {
 public:
  virtual ~Projector() = default;

  virtual int state_dim() const = 0;
  // Every state activates exactly this many features.
  virtual int num_active() const = 0;
  // Feature indices lie in [0, num_features()).
  virtual uint32_t num_features() const = 0;
  // Writes the num_active() active feature indices of `state` (state_dim() finite values,
  // asserted) into `active` (num_active() entries, asserted).
  virtual void Project(absl::Span<const double> state, absl::Span<uint32_t> active) const = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_APPROX_PROJECTOR_H_
