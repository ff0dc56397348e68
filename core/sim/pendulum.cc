#include "core/sim/pendulum.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <utility>

#include "Eigen/Core"
#include "absl/strings/str_cat.h"
#include "core/sim/integrator.h"
#include "core/util/angle.h"
#include "core/util/validate.h"

namespace dynamem {
namespace {}  // namespace

PendulumParams PendulumParams::Table41() {
  PendulumParams p;
  p.m = 0.1;
  p.J = 1.91e-4;
  p.g = 9.81;
  p.l = 0.1;
  p.b = 0.01;
  p.KR = 9.5;
  p.Kt = 5.36;
  return p;
}

absl::Status PendulumOptions::Validate() const {
  constexpr const char* kType = "PendulumOptions";
  for (const auto& [field, value] : {std::pair<const char*, double>{"params.J", params.J},
                                     {"params.KR", params.KR},
                                     {"sample_time", sample_time},
                                     {"max_velocity", max_velocity}}) {
    if (absl::Status s = CheckPositive(absl::StrCat(kType, ".", field), value); !s.ok()) return s;
  }
  for (const auto& [field, value] : {std::pair<const char*, double>{"params.m", params.m},
                                     {"params.g", params.g},
                                     {"params.l", params.l},
                                     {"params.b", params.b},
                                     {"params.Kt", params.Kt}}) {
    if (absl::Status s = CheckNonNegative(absl::StrCat(kType, ".", field), value); !s.ok())
      return s;
  }
  if (substeps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("PendulumOptions.substeps must be >= 1, got ", substeps));
  }
  return absl::OkStatus();
}

absl::StatusOr<PendulumDynamics> PendulumDynamics::Create(const PendulumOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return PendulumDynamics(options);
}

PendulumDynamics::PendulumDynamics(const PendulumOptions& options) : options_(options) {
  const PendulumParams& p = options.params;
  gravity_ = p.m * p.g * p.l / p.J;
  damping_ = (p.b + (options.back_emf ? p.Kt * p.Kt / p.KR : 0.0)) / p.J;
  input_gain_ = p.Kt / (p.KR * p.J);
}

double PendulumDynamics::Acceleration(double theta, double omega, double u) const {
  return gravity_ * std::sin(theta) - damping_ * omega + input_gain_ * u;
}

double PendulumDynamics::Energy(double theta, double omega) const {
  const PendulumParams& p = options_.params;
  return 0.5 * p.J * omega * omega + p.m * p.g * p.l * std::cos(theta);
}

void PendulumDynamics::Integrate(absl::Span<const double> from, double u, double duration,
                                 absl::Span<double> to) const {
  assert(from.size() == 2 && to.size() == 2);
  const auto f = [this](const Eigen::Vector2d& x, double v) {
    return Eigen::Vector2d(x[1], Acceleration(x[0], x[1], v));
  };
  const Eigen::Vector2d x =
      Rk4Integrate(f, Eigen::Vector2d(from[0], from[1]), u, duration, options_.substeps);
  to[0] = WrapAngle(x[0]);
  to[1] = std::clamp(x[1], -options_.max_velocity, options_.max_velocity);
}

absl::Status PendulumDynamics::Step(absl::Span<const double> state, absl::Span<const double> action,
                                    absl::Span<double> next_state) const {
  assert(action.size() == 1);
  Integrate(state, action[0], options_.sample_time, next_state);
  return absl::OkStatus();
}

absl::Status PendulumDynamics::StepBackward(absl::Span<const double> next_state,
                                            absl::Span<const double> action,
                                            absl::Span<double> state) const {
  assert(action.size() == 1);
  Integrate(next_state, action[0], -options_.sample_time, state);
  return absl::OkStatus();
}

absl::Status PendulumTaskOptions::Validate() const {
  constexpr const char* kType = "PendulumTaskOptions";
  if (voltages.empty()) {
    return absl::InvalidArgumentError("PendulumTaskOptions.voltages must not be empty");
  }
  for (size_t i = 0; i < voltages.size(); ++i) {
    if (!std::isfinite(voltages[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("PendulumTaskOptions.voltages[", i, "] must be finite, got ", voltages[i]));
    }
  }
  if (!std::isfinite(start_theta) || !std::isfinite(start_omega)) {
    return absl::InvalidArgumentError(
        absl::StrCat("PendulumTaskOptions.start_theta and .start_omega must be finite, got ",
                     start_theta, " and ", start_omega));
  }
  for (const auto& [field, value] :
       {std::pair<const char*, double>{"q_theta", q_theta}, {"q_omega", q_omega}, {"r_u", r_u}}) {
    if (absl::Status s = CheckNonNegative(absl::StrCat(kType, ".", field), value); !s.ok())
      return s;
  }
  for (const auto& [field, value] : {std::pair<const char*, double>{"goal_theta", goal_theta},
                                     {"goal_omega", goal_omega},
                                     {"max_velocity", max_velocity}}) {
    if (absl::Status s = CheckPositive(absl::StrCat(kType, ".", field), value); !s.ok()) return s;
  }
  if (max_steps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("PendulumTaskOptions.max_steps must be >= 1, got ", max_steps));
  }
  return absl::OkStatus();
}

namespace {

StateSpace PendulumStateSpace(double max_velocity) {
  StateSpace space;
  space.lower = {-M_PI, -max_velocity};
  space.upper = {M_PI, max_velocity};
  space.periodic = {true, false};
  return space;
}

std::vector<std::vector<double>> VoltageActions(const std::vector<double>& voltages) {
  std::vector<std::vector<double>> actions;
  for (double u : voltages) actions.push_back({u});
  return actions;
}

}  // namespace

absl::StatusOr<PendulumTask> PendulumTask::Create(const PendulumTaskOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return PendulumTask(options);
}

PendulumTask::PendulumTask(const PendulumTaskOptions& options)
    : Task(PendulumStateSpace(options.max_velocity), VoltageActions(options.voltages),
           options.max_steps),
      options_(options) {}

void PendulumTask::Start(std::mt19937_64& rng, absl::Span<double> state) const {
  assert(state.size() == 2);
  state[0] = options_.start_theta;
  state[1] = options_.start_omega;
}

double PendulumTask::Reward(absl::Span<const double> state, int action,
                            absl::Span<const double> next_state) const {
  const absl::Span<const double> x =
      options_.reward_state == PendulumRewardState::kReached ? next_state : state;
  const double theta = WrapAngle(x[0]);
  const double omega = x[1];
  const double u = options_.voltages[action];
  return -(options_.q_theta * theta * theta + options_.q_omega * omega * omega +
           options_.r_u * u * u);
}

bool PendulumTask::IsTerminal(absl::Span<const double> state) const {
  return std::fabs(WrapAngle(state[0])) < options_.goal_theta &&
         std::fabs(state[1]) < options_.goal_omega;
}

}  // namespace dynamem
