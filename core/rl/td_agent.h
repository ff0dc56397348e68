// TdAgent: SARSA and Q-learning (thesis Algorithm 2, Section 2-3-2) over a QFunction with
// epsilon-greedy exploration, and the base of the model-learning agents: after every real update
// it calls the Plan hook with the transition just learned and a fresh PlanningBudget, and gives
// subclasses the TD update of a model transition (counted as a model update). Dyna (random
// (s, a) pairs), prioritized sweeping (a queue over lead-ins) and Look-Ahead Dyna (the model run
// ahead from the current state and action) are subclasses that override Plan and own a Model.
//
// Owns its QFunction and its random generator (seeded from the options: the same seed and the
// same inputs give the same actions). Not thread-safe; one thread drives an agent.
#ifndef DYNAMEM_CORE_RL_TD_AGENT_H_
#define DYNAMEM_CORE_RL_TD_AGENT_H_

#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/approx/q_function.h"
#include "core/rl/agent.h"
#include "core/rl/epsilon_greedy.h"
#include "core/rl/planning_budget.h"

namespace dynamem {

enum class TdRule {
  // delta = r + gamma Q(s', a') - Q(s, a), a' the action the policy takes next (on-policy).
  kSarsa,
  // delta = r + gamma max_a Q(s', a) - Q(s, a) (off-policy).
  kQLearning,
};

struct TdAgentOptions {
  TdRule rule = TdRule::kSarsa;
  // Learning rate: Q(s, a) moves alpha * delta per update. Default 0.8 (thesis). In (0, 1].
  double alpha = 0.8;
  // Discount factor. Default 0.98 (thesis). In [0, 1].
  double gamma = 0.98;
  // Exploration rate per trial; default the thesis' max(0.1 * 0.99^n_t, 0.001).
  EpsilonSchedule epsilon;
  // The model transitions per real step of agents that plan (default N_m = 3); SARSA and
  // Q-learning themselves make none.
  PlanningBudgetOptions planning;
  // Seed of the agent's generator (exploration, and the random choices of planning agents).
  uint64_t seed = 1;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

// What the Plan hook sees after each real update (and at the start of a trial).
struct PlanContext {
  // False at the start of a trial: no transition yet, only the current state and action.
  bool has_transition = false;
  // The real transition just learned from (valid when has_transition).
  absl::Span<const double> state;
  int action = -1;
  double reward = 0.0;
  absl::Span<const double> next_state;
  bool terminal = false;
  double delta = 0.0;  // its TD error before the update
  // The state the system is in now and the action the agent applies there; -1 when the trial
  // has ended.
  absl::Span<const double> current_state;
  int current_action = -1;
};

class TdAgent : public Agent {
 public:
  // INVALID_ARGUMENT on invalid options or a null QFunction.
  static absl::StatusOr<std::unique_ptr<TdAgent>> Create(const TdAgentOptions& options,
                                                         std::unique_ptr<QFunction> q);
  TdAgent(const TdAgent&) = delete;
  TdAgent& operator=(const TdAgent&) = delete;

  // INVALID_ARGUMENT (naming the field) on a state of the wrong size or with non-finite values;
  // FAILED_PRECONDITION when Step or End comes outside a trial.
  absl::StatusOr<int> Start(absl::Span<const double> state) override;
  absl::StatusOr<int> Step(double reward, absl::Span<const double> next_state) override;
  absl::Status End(double reward, absl::Span<const double> next_state, bool terminal) override;
  const AgentCounters& counters() const override { return counters_; }

  const QFunction& q_function() const { return *q_; }
  const TdAgentOptions& options() const { return options_; }
  // The exploration rate of the current (or last) trial.
  double epsilon() const { return epsilon_; }

 protected:
  // Arguments already validated (subclasses call CheckArguments in their Create).
  TdAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q);
  static absl::Status CheckArguments(const TdAgentOptions& options, const QFunction* q);

  // The planning hook, called after every real update (and at Start, without a transition) with
  // a budget fresh from options().planning. The default plans nothing.
  virtual absl::Status Plan(const PlanContext& context, PlanningBudget& budget);

  // Q(state, action) (encodes `state`).
  double ValueOf(absl::Span<const double> state, int action);
  // The bootstrap value of `state` under the learning rule: Q(s', a') with a' drawn by the
  // epsilon-greedy policy (SARSA) or max_a Q(s', a) (Q-learning).
  double BootstrapValue(absl::Span<const double> state);
  // One model update: Q(state, action) towards `target`; returns delta. Counted in
  // counters().model_updates.
  double ModelUpdateTowards(absl::Span<const double> state, int action, double target);
  // One model update from the transition (state, action) -> (reward, next_state): the target is
  // reward, plus gamma * BootstrapValue(next_state) unless `terminal`. Returns delta.
  double ModelUpdate(absl::Span<const double> state, int action, double reward,
                     absl::Span<const double> next_state, bool terminal);
  // Counts a model answer that was discarded.
  void CountDiscarded() { ++counters_.model_discarded; }

  std::mt19937_64& rng() { return rng_; }

 private:
  absl::Status CheckState(absl::Span<const double> state, const char* field) const;
  // The TD target of a real transition: `reward` when terminal, else reward + gamma times the
  // bootstrap value of next_state, whose epsilon-greedy next action goes to *next_action
  // (next_features_ and values_ then hold next_state's encoding and values).
  double Target(double reward, absl::Span<const double> next_state, bool terminal,
                int* next_action);
  // The real update of the pending transition (state_, action_) -> (reward, next_state), then
  // planning; *next_action gets the policy's next action at next_state.
  absl::Status LearnAndPlan(double reward, absl::Span<const double> next_state, bool terminal,
                            bool trial_continues, int* next_action);
  absl::Status RunPlan(const PlanContext& context);

  TdAgentOptions options_;
  std::unique_ptr<QFunction> q_;
  std::mt19937_64 rng_;
  AgentCounters counters_;
  double epsilon_ = 0.0;
  bool in_trial_ = false;
  std::vector<double> state_;  // s of the pending transition
  int action_ = -1;            // a of the pending transition
  Features features_;          // encoding of state_
  Features next_features_;     // encoding of the state reached
  Features plan_features_;     // scratch for model updates
  std::vector<double> values_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_TD_AGENT_H_
