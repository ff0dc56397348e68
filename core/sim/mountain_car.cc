#include "core/sim/mountain_car.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::Status MountainCarDynamics::Step(absl::Span<const double> state,
                                       absl::Span<const double> action,
                                       absl::Span<double> next_state) const {
  assert(state.size() == 2 && action.size() == 1 && next_state.size() == 2);
  double v = state[1] + 0.001 * action[0] - 0.0025 * std::cos(3.0 * state[0]);
  v = std::clamp(v, -kMountainCarMaxSpeed, kMountainCarMaxSpeed);
  const double x = std::clamp(state[0] + v, kMountainCarMinPosition, kMountainCarMaxPosition);
  if (x == kMountainCarMinPosition) v = 0.0;
  next_state[0] = x;
  next_state[1] = v;
  return absl::OkStatus();
}

absl::StatusOr<BoxTask> MakeMountainCarTask(const MountainCarTaskOptions& options) {
  const auto in_bounds = [](double x) {
    return x >= kMountainCarMinPosition && x <= kMountainCarMaxPosition;
  };
  if (!in_bounds(options.start_lower) || !in_bounds(options.start_upper) ||
      !(options.start_lower <= options.start_upper)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "MountainCarTaskOptions.start_lower <= start_upper must hold within [-1.2, 0.5], got ",
        options.start_lower, " and ", options.start_upper));
  }
  if (!in_bounds(options.goal_position)) {
    return absl::InvalidArgumentError(
        absl::StrCat("MountainCarTaskOptions.goal_position must be in [-1.2, 0.5], got ",
                     options.goal_position));
  }
  if (options.max_steps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("MountainCarTaskOptions.max_steps must be >= 1, got ", options.max_steps));
  }
  BoxTaskOptions box;
  box.space.lower = {kMountainCarMinPosition, -kMountainCarMaxSpeed};
  box.space.upper = {kMountainCarMaxPosition, kMountainCarMaxSpeed};
  box.actions = {{-1.0}, {0.0}, {1.0}};
  box.start.lower = {options.start_lower, 0.0};
  box.start.upper = {options.start_upper, 0.0};
  box.goals.push_back(StateBox{{options.goal_position, -kMountainCarMaxSpeed},
                               {kMountainCarMaxPosition, kMountainCarMaxSpeed}});
  box.max_steps = options.max_steps;
  box.reward.kind = RewardKind::kConstant;
  box.reward.step = -1.0;
  return BoxTask::Create(box);
}

}  // namespace dynamem
