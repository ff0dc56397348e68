#include "core/rl/session_defaults.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/approx/linear_q_function.h"

namespace dynamem {

int DefaultK(int state_dim, int action_dim) {
  assert(state_dim >= 1 && action_dim >= 1);
  const int64_t columns = int64_t{state_dim} + action_dim + 1;
  return static_cast<int>(std::clamp<int64_t>(2 * columns, 3, 4096));
}

absl::StatusOr<TileCodedQOptions> DefaultTileCoding(int state_dim, int num_actions,
                                                    uint64_t budget_bytes) {
  if (state_dim < 1 || num_actions < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("DefaultTileCoding: state_dim and num_actions must be >= 1, got ", state_dim,
                     " and ", num_actions));
  }
  TileCodedQOptions q;
  q.init_low = q.init_high = kDefaultInitialValue;
  const int n = std::clamp(static_cast<int>(std::lround(60.0 / state_dim)), 6, 30);
  q.tiles.assign(state_dim, n);
  const uint64_t weights_in_budget = budget_bytes / sizeof(double);
  const uint64_t per_action = std::min(weights_in_budget, LinearQFunction::kMaxWeights) /
                              static_cast<uint64_t>(num_actions);
  if (per_action < static_cast<uint64_t>(q.num_tilings)) {
    return absl::InvalidArgumentError(absl::StrCat("DefaultTileCoding: budget_bytes ", budget_bytes,
                                                   " holds fewer than ", q.num_tilings,
                                                   " weights per action"));
  }
  // Dense features: num_tilings * (n + 1)^state_dim, counted in doubles so as not to overflow.
  const double dense = q.num_tilings * std::pow(n + 1.0, state_dim);
  if (dense > static_cast<double>(per_action)) {
    q.hash_size = static_cast<uint32_t>(std::min<uint64_t>(per_action, UINT32_MAX));
  }
  return q;
}

absl::StatusOr<AgentConfig> NewSessionAgentConfig(AgentKind kind, const Task& task,
                                                  uint64_t budget_bytes) {
  absl::StatusOr<TileCodedQOptions> q =
      DefaultTileCoding(task.state_dim(), task.num_actions(), budget_bytes);
  if (!q.ok()) return q.status();
  AgentConfig config;
  config.kind = kind;
  config.q = *q;
  config.model.k = DefaultK(task.state_dim(), task.action_dim());
  config.limit = IntervalLimit::kNone;
  config.model.learn_termination = true;
  config.model.clamp_reward = true;
  config.dyna.start = PlanningStart::kVisited;
  config.dyna.perturbation = kDefaultPlanningPerturbation;
  if (UsesLearnedModel(kind)) config.td.alpha = kModelBasedAlpha;
  return config;
}

}  // namespace dynamem
