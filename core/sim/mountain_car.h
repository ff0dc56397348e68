// The mountain car of Moore (1990) in the form of Sutton & Barto (2018, Example 10.1) as
// Dynamics and a BoxTask: an underpowered car in a valley must rock back and forth to reach the
// top of the right hill; the reward is -1 per step until it does (a sparse goal). State
// [x, v]; action the throttle in {-1, 0, +1}; one step of the book's discrete-time equations
//
//   v' = clip(v + 0.001 a - 0.0025 cos(3 x), -0.07, 0.07),   x' = clip(x + v', -1.2, 0.5)
//
// with v' = 0 when x' reaches the left bound. Immutable after Create: const, pure, thread-safe.
#ifndef DYNAMEM_CORE_SIM_MOUNTAIN_CAR_H_
#define DYNAMEM_CORE_SIM_MOUNTAIN_CAR_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/box_task.h"
#include "core/rl/dynamics.h"

namespace dynamem {

inline constexpr double kMountainCarMinPosition = -1.2;
inline constexpr double kMountainCarMaxPosition = 0.5;
inline constexpr double kMountainCarMaxSpeed = 0.07;

class MountainCarDynamics final : public Dynamics {
 public:
  int state_dim() const override { return 2; }
  int action_dim() const override { return 1; }
  // The book's time step, one unit.
  double sample_time() const override { return 1.0; }
  absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                    absl::Span<double> next_state) const override;
};

struct MountainCarTaskOptions {
  // Start x uniform in [start_lower, start_upper], v = 0. Defaults -0.6 and -0.4 (the book's).
  // Within the position bounds, start_lower <= start_upper.
  double start_lower = -0.6;
  double start_upper = -0.4;
  // Goal: x >= goal_position. Default 0.5, the top (the right bound). In the position bounds.
  double goal_position = kMountainCarMaxPosition;
  // Step limit. Default 1000. >= 1.
  int max_steps = 1000;
  // The reward: -1 per step, the goal's step included.
};

// The task: BoxTask over [-1.2, 0.5] x [-0.07, 0.07], actions {-1, 0, 1}, the goal box
// x >= goal_position and the known reward -1 per step. INVALID_ARGUMENT naming the field.
absl::StatusOr<BoxTask> MakeMountainCarTask(const MountainCarTaskOptions& options = {});

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_MOUNTAIN_CAR_H_
