// MakeAgent: builds any agent of the thesis' Chapter 4 experiments by name (SARSA, Q-learning,
// Dyna, prioritized sweeping, Look-Ahead Dyna, Dyna with the exact model) over a task, each with
// its tile-coded value function and, for the model-learning ones, its model: the LLR model
// (LearnedModel, with one of the named interval limits) or the exact simulator. Pure functions;
// the returned agent owns its value function and model and borrows `task` and `exact_dynamics`
// (they must outlive it). Each agent is driven by one thread.
#ifndef DYNAMEM_CORE_RL_AGENT_FACTORY_H_
#define DYNAMEM_CORE_RL_AGENT_FACTORY_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/rl/dyna_agent.h"
#include "core/rl/dynamics.h"
#include "core/rl/learned_model.h"
#include "core/rl/model_based_agent.h"
#include "core/rl/prioritized_sweeping_agent.h"
#include "core/rl/task.h"
#include "core/rl/td_agent.h"
#include "core/rl/tile_coded_q.h"

namespace dynamem {

enum class AgentKind {
  kSarsa,      // "sarsa": Algorithm 2, on-policy
  kQLearning,  // "qlearning": Algorithm 2, off-policy
  kDyna,       // "dyna": Algorithm 3 over the LLR model
  kPs,         // "ps": Algorithm 4 with the lead-ins of Algorithm 5 (LLR inverse model)
  kLaDyna,     // "ladyna": Algorithm 6 over the LLR model
  kDynaExact,  // "dyna-exact": Algorithm 3 over the exact simulator (Fig. 4-8)
};

// The interval limits of Section 4-4, named after the thesis' reasoning, on [theta, omega]:
enum class IntervalLimit {
  kTight,       // "tight": [0.001, 0.01]
  kResolution,  // "resolution": [0.01, 0.1], the tile coding's final resolution
  kTile,        // "tile": [0.2094, 2.0944], one tile
  kNone,        // "none": [inf, inf]
};

// The command-line names above; INVALID_ARGUMENT listing the allowed names otherwise.
absl::StatusOr<AgentKind> ParseAgentKind(absl::string_view name);
absl::string_view AgentKindName(AgentKind kind);
absl::StatusOr<IntervalLimit> ParseIntervalLimit(absl::string_view name);
absl::string_view IntervalLimitName(IntervalLimit limit);

// True for dyna, ps and ladyna: the agents whose model is learned, so `limit` applies.
bool UsesLearnedModel(AgentKind kind);
// True for ps, the one agent that asks its model for lead-ins (LearnedModelOptions::lead_ins).
bool UsesLeadIns(AgentKind kind);

// The limit on each of `state_dim` state dimensions. The named finite limits are the pendulum's
// [theta, omega] (state_dim 2); kNone fits any dimension. INVALID_ARGUMENT otherwise.
absl::StatusOr<std::vector<double>> IntervalLimitValues(IntervalLimit limit, int state_dim);

struct AgentConfig {
  AgentKind kind = AgentKind::kSarsa;
  // Applied to the LLR model's state dimensions; ignored by agents without a learned model.
  // Default tile ([0.2094, 2.0944]).
  IntervalLimit limit = IntervalLimit::kTile;
  // alpha 0.8, gamma 0.98, the epsilon schedule, N_m = 3, the seed (thesis defaults). The rule
  // is set by `kind` for sarsa and qlearning; the model-learning agents use `td.rule` (SARSA by
  // default, as in the thesis' Algorithms 3, 4 and 6).
  TdAgentOptions td;
  // The value function: 20 tilings of 30 x 30 tiles (thesis defaults).
  TileCodedQOptions q;
  // The LLR model: K = 5, the unscaled 1-norm on [theta, omega, u], the reward predicted.
  // An empty model.interval_limit (the default) is filled from `limit`; a given one is used as
  // it is and `limit` is ignored.
  LearnedModelOptions model;
  // The queue of prioritized sweeping (bound, threshold).
  PrioritizedSweepingOptions ps;
  // Where Dyna's planning starts (dyna and dyna-exact); default uniform, the thesis'.
  DynaOptions dyna;
  // Optional, for the model-based agents: sees each model-generated (state, action) pair
  // (Figs. 4-6 and 4-13). Empty means none.
  ModelUpdateObserver on_model_update;
};

// INVALID_ARGUMENT (naming the field) on invalid options, a dyna-exact without
// `exact_dynamics`, or dynamics whose dimensions do not fit the task. `exact_dynamics` is read
// only by dyna-exact and may be null otherwise. The model-based agents are ModelBasedAgents
// (dynamic_cast for last_planned() or the model).
absl::StatusOr<std::unique_ptr<TdAgent>> MakeAgent(const AgentConfig& config, const Task& task,
                                                   const Dynamics* exact_dynamics);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_AGENT_FACTORY_H_
