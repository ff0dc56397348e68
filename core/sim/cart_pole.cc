#include "core/sim/cart_pole.h"

#include <cassert>
#include <limits>
#include <utility>

#include "Eigen/Core"
#include "absl/strings/str_cat.h"
#include "core/sim/integrator.h"
#include "core/util/validate.h"

namespace dynamem {

absl::Status CartPoleOptions::Validate() const {
  for (const auto& [field, value] : {std::pair<const char*, double>{"gravity", gravity},
                                     {"cart_mass", cart_mass},
                                     {"pole_mass", pole_mass},
                                     {"half_length", half_length},
                                     {"sample_time", sample_time}}) {
    if (absl::Status s = CheckPositive(absl::StrCat("CartPoleOptions.", field), value); !s.ok()) {
      return s;
    }
  }
  if (substeps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("CartPoleOptions.substeps must be >= 1, got ", substeps));
  }
  return absl::OkStatus();
}

absl::StatusOr<CartPoleDynamics> CartPoleDynamics::Create(const CartPoleOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return CartPoleDynamics(options);
}

void CartPoleDynamics::Accelerations(absl::Span<const double> state, double force, double* x_acc,
                                     double* theta_acc) const {
  const CartPoleOptions& o = options_;
  const double total = o.cart_mass + o.pole_mass;
  const double ml = o.pole_mass * o.half_length;
  const double sin_t = std::sin(state[2]), cos_t = std::cos(state[2]);
  const double temp = (force + ml * state[3] * state[3] * sin_t) / total;
  *theta_acc = (o.gravity * sin_t - cos_t * temp) /
               (o.half_length * (4.0 / 3.0 - o.pole_mass * cos_t * cos_t / total));
  *x_acc = temp - ml * *theta_acc * cos_t / total;
}

double CartPoleDynamics::Energy(absl::Span<const double> state) const {
  const CartPoleOptions& o = options_;
  const double ml = o.pole_mass * o.half_length;
  return 0.5 * (o.cart_mass + o.pole_mass) * state[1] * state[1] +
         ml * std::cos(state[2]) * state[1] * state[3] +
         2.0 / 3.0 * ml * o.half_length * state[3] * state[3] + ml * o.gravity * std::cos(state[2]);
}

double CartPoleDynamics::Momentum(absl::Span<const double> state) const {
  const CartPoleOptions& o = options_;
  return (o.cart_mass + o.pole_mass) * state[1] +
         o.pole_mass * o.half_length * std::cos(state[2]) * state[3];
}

absl::Status CartPoleDynamics::Step(absl::Span<const double> state, absl::Span<const double> action,
                                    absl::Span<double> next_state) const {
  assert(state.size() == 4 && action.size() == 1 && next_state.size() == 4);
  using Vector4 = Eigen::Matrix<double, 4, 1>;
  const auto f = [this](const Vector4& x, double force) {
    double x_acc, theta_acc;
    Accelerations(absl::MakeConstSpan(x.data(), 4), force, &x_acc, &theta_acc);
    return Vector4(x[1], x_acc, x[3], theta_acc);
  };
  const Vector4 x = Rk4Integrate(f, Vector4(state[0], state[1], state[2], state[3]), action[0],
                                 options_.sample_time, options_.substeps);
  for (int d = 0; d < 4; ++d) next_state[d] = x[d];
  return absl::OkStatus();
}

absl::StatusOr<BoxTask> MakeCartPoleTask(const CartPoleTaskOptions& options) {
  for (const auto& [field, value] : {std::pair<const char*, double>{"force", options.force},
                                     {"track", options.track},
                                     {"max_angle", options.max_angle},
                                     {"max_speed", options.max_speed},
                                     {"max_angular_speed", options.max_angular_speed}}) {
    if (absl::Status s = CheckPositive(absl::StrCat("CartPoleTaskOptions.", field), value);
        !s.ok()) {
      return s;
    }
  }
  if (absl::Status s = CheckNonNegative("CartPoleTaskOptions.start", options.start); !s.ok()) {
    return s;
  }
  constexpr double kInf = std::numeric_limits<double>::infinity();
  BoxTaskOptions box;
  box.space.lower = {-options.track, -options.max_speed, -options.max_angle,
                     -options.max_angular_speed};
  box.space.upper = {options.track, options.max_speed, options.max_angle,
                     options.max_angular_speed};
  box.actions = {{-options.force}, {options.force}};
  box.start.lower.assign(4, -options.start);
  box.start.upper.assign(4, options.start);
  box.safe.lower = {-options.track, -kInf, -options.max_angle, -kInf};
  box.safe.upper = {options.track, kInf, options.max_angle, kInf};
  box.max_steps = options.max_steps;
  box.reward.kind = RewardKind::kConstant;
  box.reward.step = 0.0;
  box.reward.failure = -1.0;
  absl::StatusOr<BoxTask> task = BoxTask::Create(box);
  if (!task.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("CartPoleTaskOptions: ", task.status().message()));
  }
  return task;
}

}  // namespace dynamem
