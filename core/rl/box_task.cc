#include "core/rl/box_task.h"

#include <cassert>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dynamem {
namespace {

absl::Status CheckWeights(const std::vector<double>& weights, int dim, absl::string_view field) {
  if (static_cast<int>(weights.size()) != dim) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " must have ", dim, " entries, got ", weights.size()));
  }
  for (size_t i = 0; i < weights.size(); ++i) {
    if (!(weights[i] >= 0.0 && std::isfinite(weights[i]))) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "] must be finite and >= 0, got ", weights[i]));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckOptionalFinite(const std::optional<double>& value, absl::string_view field) {
  if (value.has_value() && !std::isfinite(*value)) {
    return absl::InvalidArgumentError(absl::StrCat(field, " must be finite, got ", *value));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status StateBox::Validate(int dim, absl::string_view field) const {
  if (static_cast<int>(lower.size()) != dim || static_cast<int>(upper.size()) != dim) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".lower and .upper must have ", dim,
                                                   " entries, got ", lower.size(), " and ",
                                                   upper.size()));
  }
  for (int d = 0; d < dim; ++d) {
    if (!(lower[d] <= upper[d])) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".lower[", d, "] <= upper[", d, "] must hold, got ", lower[d], " and ", upper[d]));
    }
  }
  return absl::OkStatus();
}

bool StateBox::Contains(const StateSpace& space, absl::Span<const double> state) const {
  for (size_t d = 0; d < lower.size(); ++d) {
    const double x = space.Wrap(static_cast<int>(d), state[d]);
    if (!(x >= lower[d] && x <= upper[d])) return false;
  }
  return true;
}

absl::Status KnownReward::Validate(int state_dim, int action_dim) const {
  if (!std::isfinite(step)) {
    return absl::InvalidArgumentError(absl::StrCat("KnownReward.step must be finite, got ", step));
  }
  if (absl::Status s = CheckOptionalFinite(goal, "KnownReward.goal"); !s.ok()) return s;
  if (absl::Status s = CheckOptionalFinite(failure, "KnownReward.failure"); !s.ok()) return s;
  if (kind != RewardKind::kQuadratic) return absl::OkStatus();
  if (absl::Status s = CheckWeights(state_weights, state_dim, "KnownReward.state_weights");
      !s.ok()) {
    return s;
  }
  return CheckWeights(action_weights, action_dim, "KnownReward.action_weights");
}

absl::Status BoxTaskOptions::Validate() const {
  if (absl::Status s = space.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("BoxTaskOptions.space: ", s.message()));
  }
  const int dim = space.dim();
  if (actions.empty() || actions.front().empty()) {
    return absl::InvalidArgumentError(
        "BoxTaskOptions.actions must hold at least one action of at least one input");
  }
  for (size_t a = 0; a < actions.size(); ++a) {
    if (actions[a].size() != actions.front().size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("BoxTaskOptions.actions[", a, "] must have ", actions.front().size(),
                       " inputs like actions[0], got ", actions[a].size()));
    }
    for (double u : actions[a]) {
      if (!std::isfinite(u)) {
        return absl::InvalidArgumentError(
            absl::StrCat("BoxTaskOptions.actions[", a, "] must be finite"));
      }
    }
  }
  if (!start.lower.empty() || !start.upper.empty()) {
    if (absl::Status s = start.Validate(dim, "BoxTaskOptions.start"); !s.ok()) return s;
    for (int d = 0; d < dim; ++d) {
      if (!std::isfinite(start.lower[d]) || !std::isfinite(start.upper[d])) {
        return absl::InvalidArgumentError(
            absl::StrCat("BoxTaskOptions.start bounds must be finite, dimension ", d));
      }
    }
  }
  for (size_t g = 0; g < goals.size(); ++g) {
    if (absl::Status s = goals[g].Validate(dim, absl::StrCat("BoxTaskOptions.goals[", g, "]"));
        !s.ok()) {
      return s;
    }
  }
  if (!safe.lower.empty() || !safe.upper.empty()) {
    if (absl::Status s = safe.Validate(dim, "BoxTaskOptions.safe"); !s.ok()) return s;
  }
  if (max_steps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("BoxTaskOptions.max_steps must be >= 1, got ", max_steps));
  }
  return reward.Validate(dim, static_cast<int>(actions.front().size()));
}

absl::StatusOr<BoxTask> BoxTask::Create(const BoxTaskOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return BoxTask(options);
}

BoxTask::BoxTask(const BoxTaskOptions& options)
    : Task(options.space, options.actions, options.max_steps), options_(options) {}

void BoxTask::Start(std::mt19937_64& rng, absl::Span<double> state) const {
  const StateSpace& space = state_space();
  assert(static_cast<int>(state.size()) == space.dim());
  for (int d = 0; d < space.dim(); ++d) {
    if (options_.start.lower.empty()) {
      state[d] = 0.5 * (space.lower[d] + space.upper[d]);
    } else if (options_.start.lower[d] == options_.start.upper[d]) {
      state[d] = options_.start.lower[d];
    } else {
      state[d] = std::uniform_real_distribution<double>(options_.start.lower[d],
                                                        options_.start.upper[d])(rng);
    }
  }
}

bool BoxTask::InGoal(absl::Span<const double> state) const {
  for (const StateBox& goal : options_.goals) {
    if (goal.Contains(state_space(), state)) return true;
  }
  return false;
}

bool BoxTask::IsFailure(absl::Span<const double> state) const {
  return !options_.safe.lower.empty() && !options_.safe.Contains(state_space(), state);
}

bool BoxTask::IsTerminal(absl::Span<const double> state) const {
  return InGoal(state) || IsFailure(state);
}

double ChargeKnownReward(const KnownReward& reward, const StateSpace& space,
                         absl::Span<const double> u, absl::Span<const double> next_state,
                         bool in_goal, bool failure) {
  if (reward.kind == RewardKind::kLearned) return 0.0;
  if (reward.failure.has_value() && failure) return *reward.failure;
  if (reward.goal.has_value() && in_goal) return *reward.goal;
  if (reward.kind == RewardKind::kConstant) return reward.step;
  assert(static_cast<int>(reward.state_weights.size()) == space.dim());
  assert(reward.action_weights.size() == u.size());
  double cost = 0.0;
  for (int d = 0; d < space.dim(); ++d) {
    const double x = space.Wrap(d, next_state[d]);
    cost += reward.state_weights[d] * x * x;
  }
  for (size_t j = 0; j < u.size(); ++j) cost += reward.action_weights[j] * u[j] * u[j];
  return -cost;
}

std::optional<double> DeclaredEndingReward(const KnownReward& reward, Ending ending) {
  if (reward.kind == RewardKind::kLearned) return std::nullopt;
  switch (ending) {
    case Ending::kGoal:
      return reward.goal;
    case Ending::kFailure:
      return reward.failure;
    case Ending::kUnsaid:
      break;
  }
  return std::nullopt;
}

double BoxTask::Reward(absl::Span<const double> state, int action,
                       absl::Span<const double> next_state) const {
  if (options_.reward.kind == RewardKind::kLearned) return 0.0;
  return ChargeKnownReward(options_.reward, state_space(), this->action(action), next_state,
                           InGoal(next_state), IsFailure(next_state));
}

}  // namespace dynamem
