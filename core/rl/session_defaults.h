// Defaults sized to a task's dimensions, for a host that configures agents for systems it does
// not know in advance (the daemon's new sessions); the thesis' defaults (AgentConfig{}) fit its
// 2-D pendulum only. Pure functions, thread-safe.
#ifndef DYNAMEM_CORE_RL_SESSION_DEFAULTS_H_
#define DYNAMEM_CORE_RL_SESSION_DEFAULTS_H_

#include <cstdint>

#include "absl/status/statusor.h"
#include "core/rl/agent_factory.h"
#include "core/rl/task.h"
#include "core/rl/tile_coded_q.h"

namespace dynamem {

// The LLR fit over [s, u] has up to p = state_dim + action_dim + 1 columns (the bias included;
// an input constant over the neighbours, such as a discrete action they share, is dropped), and
// its interval needs K > p. K = 2p leaves K - p = p degrees of freedom, so the t quantile of a
// 95% interval is 3.18 at the smallest p = 3 and at most 2.78 from p = 4 on (the pendulum:
// K = 8; the thesis' K = 5 leaves it 1 to 2 and a quantile up to 12.7). Clamped to [3, 4096];
// arguments >= 1 (asserted).
int DefaultK(int state_dim, int action_dim);

// The default byte budget of a value function's weights: 64 MiB.
inline constexpr uint64_t kDefaultTileBudgetBytes = uint64_t{64} << 20;

// Initial weights kDefaultInitialValue. Tiles per dimension n = round(60 / state_dim) within
// [6, 30]: the thesis' 30 x 30 in 2-D,
// 15 per dimension in 4-D, 10 in 6-D, coarser as the dimension grows so that neighbouring states
// share tiles and a run visits a useful share of them. 20 tilings at every dimension (the
// thesis'), so a Q value moves alpha * delta per update whatever the dimension. Dense when
// num_tilings * (n + 1)^state_dim features x num_actions weights of 8 bytes fit in
// `budget_bytes`, else hashed into budget_bytes / (8 num_actions) features (at most
// LinearQFunction::kMaxWeights in all). INVALID_ARGUMENT when state_dim or num_actions is < 1
// or the budget holds fewer weights than one per tiling and action.
absl::StatusOr<TileCodedQOptions> DefaultTileCoding(
    int state_dim, int num_actions, uint64_t budget_bytes = kDefaultTileBudgetBytes);

// The initial value of every weight in new sessions, so every Q value starts at 0: optimistic
// for the rewards of most robots (costs, failures: every return <= 0) without being far above
// them. The thesis' uniform [0, 1] sits above every return of the cart-pole ([-1, 0]); through
// the daemon, SARSA with it does not balance within 1000 episodes (2 of 2 seeds), so
// widespread is the optimism over 16^4 tiles per tiling.
inline constexpr double kDefaultInitialValue = 0.0;

// The step size of model-based agents in new sessions: 0.4. A Q value moves alpha * delta per
// update (LinearQFunction: every active weight moves alpha * delta, undivided; alpha / 20 in
// Sutton's sum convention). At the thesis' 0.8, prioritized sweeping's values run away on the
// mountain car (past 1e306, then refused); at 0.4 and 0.2 they stay within the order of the
// returns on the cart-pole and the mountain car, and 0.4 learns both faster
// (docs/results-learning.md, "Classic control with the defaults of new sessions").
inline constexpr double kModelBasedAlpha = 0.4;

// The noise of Dyna's planning states in new sessions, a fraction of each dimension's extent
// (DynaOptions::perturbation): 0.05. On the cart-pole, Dyna without noise or with 1% never
// balances in 9 of 10 runs, and 10% learned slower at alpha 0.2.
inline constexpr double kDefaultPlanningPerturbation = 0.05;

// The configuration of `kind` on `task` that the daemon gives a new session whose options
// leave every field unset (proto/convert/options.h's FromProto; a test holds the two equal):
// AgentConfig{} (the thesis') with DefaultTileCoding, K = DefaultK, no interval limit,
// termination learned, predicted rewards clamped to the observed range, Dyna planning from
// visited states perturbed by kDefaultPlanningPerturbation (uniform planning is 3 times slower
// on the cart-pole) and, for dyna, ps and ladyna, alpha = kModelBasedAlpha. The caller sets the
// seeds, and model.known_reward when the task's reward is known (BoxTask::reward_known).
// INVALID_ARGUMENT as DefaultTileCoding.
absl::StatusOr<AgentConfig> NewSessionAgentConfig(AgentKind kind, const Task& task,
                                                  uint64_t budget_bytes = kDefaultTileBudgetBytes);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_SESSION_DEFAULTS_H_
