#include "core/sim/two_link_task.h"

#include <algorithm>
#include <cassert>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/sim/integrator.h"

namespace dynamem {

absl::Status TwoLinkDynamicsOptions::Validate() const {
  if (absl::Status s = arm.Validate(); !s.ok()) return s;
  if (!(std::isfinite(max_velocity) && max_velocity > 0.0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "TwoLinkDynamicsOptions.max_velocity must be finite and > 0, got ", max_velocity));
  }
  return absl::OkStatus();
}

absl::StatusOr<TwoLinkDynamics> TwoLinkDynamics::Create(const TwoLinkDynamicsOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  absl::StatusOr<TwoLinkArm> arm = TwoLinkArm::Create(options.arm);
  if (!arm.ok()) return arm.status();
  return TwoLinkDynamics(*std::move(arm), options.max_velocity);
}

void TwoLinkDynamics::Finish(const TwoLinkArm::State& x, absl::Span<double> out) const {
  out[0] = WrapAngle(x[0]);
  out[1] = WrapAngle(x[1]);
  out[2] = std::clamp(x[2], -max_velocity_, max_velocity_);
  out[3] = std::clamp(x[3], -max_velocity_, max_velocity_);
}

absl::Status TwoLinkDynamics::Step(absl::Span<const double> state, absl::Span<const double> action,
                                   absl::Span<double> next_state) const {
  assert(state.size() == 4 && action.size() == 2 && next_state.size() == 4);
  const TwoLinkArm::State x(state[0], state[1], state[2], state[3]);
  Finish(arm_.Step(x, TwoLinkArm::Input(action[0], action[1])), next_state);
  return absl::OkStatus();
}

absl::Status TwoLinkDynamics::StepBackward(absl::Span<const double> next_state,
                                           absl::Span<const double> action,
                                           absl::Span<double> state) const {
  assert(state.size() == 4 && action.size() == 2 && next_state.size() == 4);
  const TwoLinkArm::State x(next_state[0], next_state[1], next_state[2], next_state[3]);
  const TwoLinkArm::Input u = arm_.ClipInput(TwoLinkArm::Input(action[0], action[1]));
  const TwoLinkArm::State previous =
      Rk4Integrate([this](const TwoLinkArm::State& s,
                          const TwoLinkArm::Input& v) { return arm_.Derivative(s, v); },
                   x, u, -arm_.options().sample_time, arm_.options().substeps);
  Finish(previous, state);
  return absl::OkStatus();
}

absl::Status TwoLinkTaskOptions::Validate() const {
  for (const auto& [field, levels] :
       {std::pair<const char*, const std::vector<double>*>{"torques1", &torques1},
        {"torques2", &torques2}}) {
    if (levels->empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("TwoLinkTaskOptions.", field, " must not be empty"));
    }
    for (size_t i = 0; i < levels->size(); ++i) {
      if (!std::isfinite((*levels)[i])) {
        return absl::InvalidArgumentError(absl::StrCat("TwoLinkTaskOptions.", field, "[", i,
                                                       "] must be finite, got ", (*levels)[i]));
      }
    }
  }
  if (start.size() != 4 ||
      !std::all_of(start.begin(), start.end(), [](double v) { return std::isfinite(v); })) {
    return absl::InvalidArgumentError(
        absl::StrCat("TwoLinkTaskOptions.start must have 4 finite entries, got ", start.size()));
  }
  for (const auto& [field, value] : {std::pair<const char*, double>{"goal_theta", goal_theta},
                                     {"goal_omega", goal_omega},
                                     {"max_velocity", max_velocity}}) {
    if (!(std::isfinite(value) && value > 0.0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("TwoLinkTaskOptions.", field, " must be finite and > 0, got ", value));
    }
  }
  if (!std::isfinite(goal_reward) || !std::isfinite(step_reward)) {
    return absl::InvalidArgumentError(
        absl::StrCat("TwoLinkTaskOptions.goal_reward and .step_reward must be finite, got ",
                     goal_reward, " and ", step_reward));
  }
  if (max_steps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("TwoLinkTaskOptions.max_steps must be >= 1, got ", max_steps));
  }
  return absl::OkStatus();
}

namespace {

StateSpace TwoLinkStateSpace(double max_velocity) {
  StateSpace space;
  space.lower = {-M_PI, -M_PI, -max_velocity, -max_velocity};
  space.upper = {M_PI, M_PI, max_velocity, max_velocity};
  space.periodic = {true, true, false, false};
  return space;
}

std::vector<std::vector<double>> TorquePairs(const TwoLinkTaskOptions& options) {
  std::vector<std::vector<double>> actions;
  for (double u1 : options.torques1) {
    for (double u2 : options.torques2) actions.push_back({u1, u2});
  }
  return actions;
}

}  // namespace

absl::StatusOr<TwoLinkTask> TwoLinkTask::Create(const TwoLinkTaskOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return TwoLinkTask(options);
}

TwoLinkTask::TwoLinkTask(const TwoLinkTaskOptions& options)
    : Task(TwoLinkStateSpace(options.max_velocity), TorquePairs(options), options.max_steps),
      options_(options) {}

void TwoLinkTask::Start(std::mt19937_64& rng, absl::Span<double> state) const {
  assert(state.size() == 4);
  std::copy(options_.start.begin(), options_.start.end(), state.begin());
}

bool TwoLinkTask::InGoal(absl::Span<const double> state) const {
  return std::fabs(WrapAngle(state[0])) < options_.goal_theta &&
         std::fabs(WrapAngle(state[1])) < options_.goal_theta &&
         std::fabs(state[2]) < options_.goal_omega && std::fabs(state[3]) < options_.goal_omega;
}

double TwoLinkTask::Reward(absl::Span<const double> state, int action,
                           absl::Span<const double> next_state) const {
  return InGoal(next_state) ? options_.goal_reward : options_.step_reward;
}

bool TwoLinkTask::IsTerminal(absl::Span<const double> state) const {
  return options_.goal_is_terminal && InGoal(state);
}

}  // namespace dynamem
