#include "core/rl/remote_task.h"

#include <cmath>
#include <limits>
#include <utility>

namespace dynamem {
namespace {

double WrapInto(double x, double lower, double upper) {
  if (x >= lower && x < upper) return x;
  const double period = upper - lower;
  const double wrapped = x - period * std::floor((x - lower) / period);
  return wrapped < upper ? wrapped : lower;
}

}  // namespace

RemoteTask::RemoteTask(const RemoteTaskOptions& options)
    : Task(options.space, options.actions, std::numeric_limits<int>::max()),
      goal_lower_(options.goal_lower),
      goal_upper_(options.goal_upper),
      goals_(options.goals),
      safe_(options.safe),
      reward_(options.reward) {}

void RemoteTask::Start(std::mt19937_64& rng, absl::Span<double> state) const {
  for (int d = 0; d < state_dim(); ++d) {
    state[d] = 0.5 * (state_space().lower[d] + state_space().upper[d]);
  }
}

double RemoteTask::Reward(absl::Span<const double> state, int action,
                          absl::Span<const double> next_state) const {
  if (reward_.kind == RewardKind::kLearned) return 0.0;
  return ChargeKnownReward(reward_, state_space(), this->action(action), next_state,
                           InGoal(next_state), IsFailure(next_state));
}

bool RemoteTask::InGoal(absl::Span<const double> state) const {
  for (const StateBox& goal : goals_) {
    if (goal.Contains(state_space(), state)) return true;
  }
  if (goal_lower_.empty()) return false;
  const StateSpace& space = state_space();
  for (int d = 0; d < state_dim(); ++d) {
    const double x =
        space.is_periodic(d) ? WrapInto(state[d], space.lower[d], space.upper[d]) : state[d];
    if (!(x > goal_lower_[d] && x < goal_upper_[d])) return false;
  }
  return true;
}

bool RemoteTask::IsFailure(absl::Span<const double> state) const {
  return !safe_.lower.empty() && !safe_.Contains(state_space(), state);
}

bool RemoteTask::IsTerminal(absl::Span<const double> state) const {
  return InGoal(state) || IsFailure(state);
}

absl::StatusOr<SessionConfig> MakeSessionConfig(const Task& task, std::vector<std::string> names,
                                                std::vector<double> goal_lower,
                                                std::vector<double> goal_upper,
                                                const AgentConfig& agent) {
  SessionConfig config;
  config.task.space = task.state_space();
  const int dim = config.task.space.dim();
  config.task.space.periodic.resize(dim, false);
  config.task.names = std::move(names);
  for (int a = 0; a < task.num_actions(); ++a) {
    const absl::Span<const double> values = task.action(a);
    config.task.actions.emplace_back(values.begin(), values.end());
  }
  config.task.goal_lower = std::move(goal_lower);
  config.task.goal_upper = std::move(goal_upper);

  AgentConfig hosted = agent;
  absl::StatusOr<std::vector<double>> limit = IntervalLimitValues(agent.limit, dim);
  if (!limit.ok()) return limit.status();
  hosted.model.interval_limit = *std::move(limit);
  hosted.limit = IntervalLimit::kNone;
  if (hosted.kind == AgentKind::kSarsa) hosted.td.rule = TdRule::kSarsa;
  if (hosted.kind == AgentKind::kQLearning) hosted.td.rule = TdRule::kQLearning;
  if (hosted.q.tiles.empty()) hosted.q.tiles = std::vector<int>(dim, 30);
  config.model = hosted.model;
  config.agent = std::move(hosted);
  return config;
}

}  // namespace dynamem
