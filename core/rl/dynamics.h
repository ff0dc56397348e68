// Dynamics: the equations of motion of a sampled system, x_{k+1} = f(x_k, u_k) with the input held
// over one sampling interval. An exact simulator (core/sim/) or a learned model stands behind it;
// rewards, the goal and the discrete actions belong to the Task (core/rl/task.h), not here.
// Implementations are immutable after construction: every method is const and thread-safe.
#ifndef DYNAMEM_CORE_RL_DYNAMICS_H_
#define DYNAMEM_CORE_RL_DYNAMICS_H_

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace dynamem {

class Dynamics {
 public:
  virtual ~Dynamics() = default;

  virtual int state_dim() const = 0;
  virtual int action_dim() const = 0;
  // The sampling interval Ts, s.
  virtual double sample_time() const = 0;

  // Writes x_{k+1} into `next_state` for x_k = `state` under `action`. The spans have state_dim,
  // action_dim and state_dim entries (asserted); `next_state` must not alias `state`. A learned
  // model returns an error when it cannot answer; an exact simulator always succeeds.
  virtual absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                            absl::Span<double> next_state) const = 0;

  // The inverse step: writes the x_k from which `action` leads to x_{k+1} = `next_state`, what an
  // exact model answers for the lead-ins of prioritized sweeping. UNIMPLEMENTED by default.
  virtual absl::Status StepBackward(absl::Span<const double> next_state,
                                    absl::Span<const double> action,
                                    absl::Span<double> state) const {
    return absl::UnimplementedError("Dynamics::StepBackward: this dynamics cannot run backwards");
  }
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_DYNAMICS_H_
