// TdAgent: SARSA and Q-learning (thesis Algorithm 2, Section 2-3-2) over a QFunction with
// epsilon-greedy exploration, and the base of the model-learning agents: after every real update
// it calls the Plan hook with the transition just learned and a fresh PlanningBudget, and gives
// subclasses the TD update of a model transition (counted as a model update). Dyna (random
// (s, a) pairs), prioritized sweeping (a queue over lead-ins) and Look-Ahead Dyna (the model run
// ahead from the current state and action) are subclasses that override Plan and own a Model.
//
// Beyond the Agent interface, for a host (the daemon) that shares one agent between several
// control loops: each loop keeps its trial in its own Episode and drives it with the Episode
// overloads of Start / Step / End, so trials of several robots may interleave step by step over
// one value function and model (the Agent interface drives one internal Episode). LearnTransition
// learns from a real transition that no trial of this agent made (logged data, another robot's
// batch), Act evaluates and chooses without learning, and SaveState / RestoreState turn the
// learned state into bytes and back (see SaveState for what they hold).
//
// Owns its QFunction and its random generator (seeded from the options: the same seed and the
// same inputs give the same actions); Episodes are the caller's. Not thread-safe: one thread at
// a time drives an agent and all its episodes (the scratch buffers are the agent's).
#ifndef DYNAMEM_CORE_RL_TD_AGENT_H_
#define DYNAMEM_CORE_RL_TD_AGENT_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/functional/any_invocable.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/approx/q_function.h"
#include "core/rl/agent.h"
#include "core/rl/epsilon_greedy.h"
#include "core/rl/planning_budget.h"
#include "core/rl/transition.h"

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
  Termination termination = false;
  double delta = 0.0;  // its TD error before the update
  // The state the system is in now and the action the agent applies there; -1 when the trial
  // has ended.
  absl::Span<const double> current_state;
  int current_action = -1;
};

class TdAgent : public Agent {
 public:
  // One trial driven through an agent: whether it runs, its exploration rate, and the pending
  // transition's state, action and encoding. Created empty by the caller (a control loop, a
  // robot's session) and bound at Start to the agent that runs the trial; only that agent reads
  // or changes it. A value the caller owns; not part of the agent's checkpoints.
  class Episode {
   public:
    Episode() = default;

    bool in_trial() const { return in_trial_; }
    // The exploration rate of the current (or last) trial, fixed at its Start.
    double epsilon() const { return epsilon_; }

   private:
    friend class TdAgent;

    // What a deferred Start or Step left for Learn.
    enum class Pending { kNone, kStartPlan, kStep };

    const TdAgent* agent_ = nullptr;  // the agent of the trial; not owned
    bool in_trial_ = false;
    double epsilon_ = 0.0;
    std::vector<double> state_;  // s of the pending transition
    int action_ = -1;            // a of the pending transition
    Features features_;          // encoding of state_
    // A decided but not yet learned step: its reward, the state reached and its encoding, the
    // TD target (computed when deciding, as Step always did) and the action chosen there;
    // whether the trial goes on and whether the state reached is terminal (End).
    Pending pending_ = Pending::kNone;
    double pending_reward_ = 0.0;
    double pending_target_ = 0.0;
    std::vector<double> pending_next_state_;
    Features pending_features_;
    int pending_action_ = -1;
    Termination pending_termination_ = false;
    bool pending_continues_ = false;
  };

  // When Start and Step learn. kNow: before they return (the Agent interface, the lab). kDeferred:
  // they choose the action and return it at once, leaving the step's real update and its
  // planning pending in the episode until Learn(episode). The action is the same either way:
  // the next action is drawn before the update (SARSA's target needs it) and planning comes
  // after it, so nothing of a step's learning could change it. A host that must answer at once
  // (the daemon answers the robot, then learns while the robot acts) defers; Start, Step and
  // End on an episode with learning pending make it first, so the episode's learning happens in
  // the same order, with the same random draws, as without deferring.
  enum class Learning { kNow, kDeferred };

  // INVALID_ARGUMENT on invalid options or a null QFunction.
  static absl::StatusOr<std::unique_ptr<TdAgent>> Create(const TdAgentOptions& options,
                                                         std::unique_ptr<QFunction> q);
  TdAgent(const TdAgent&) = delete;
  TdAgent& operator=(const TdAgent&) = delete;

  // The Agent interface, on the agent's own Episode. INVALID_ARGUMENT (naming the field) on a
  // state of the wrong size or with non-finite values; FAILED_PRECONDITION when Step or End
  // comes outside a trial.
  absl::StatusOr<int> Start(absl::Span<const double> state) override;
  absl::StatusOr<int> Step(double reward, absl::Span<const double> next_state) override;
  absl::Status End(double reward, absl::Span<const double> next_state, bool terminal) override;
  const AgentCounters& counters() const override { return counters_; }

  // The same on `episode`. Start takes the trial's epsilon from the schedule at the agent-wide
  // trial count (shared by every episode) and binds the episode to this agent; on an episode
  // that is still in a trial it abandons that trial, whose pending transition is not learned
  // (learning deferred there is made first: that step was answered). The planning of a call uses
  // its episode's epsilon. Step and End give FAILED_PRECONDITION as above, and for an episode whose
  // trial another agent runs.
  absl::StatusOr<int> Start(Episode& episode, absl::Span<const double> state,
                            Learning learning = Learning::kNow);
  absl::StatusOr<int> Step(Episode& episode, double reward, absl::Span<const double> next_state,
                           Learning learning = Learning::kNow);
  absl::Status End(Episode& episode, double reward, absl::Span<const double> next_state,
                   Termination termination);
  // Makes the learning a kDeferred Start or Step left in `episode`: the real update and the
  // planning (OK and nothing when none is pending). The episode advances to the step's state
  // and action even when planning fails (the action was given out); the error is returned.
  // The agent's other calls do not make it: a host that shares the agent between episodes (or
  // calls LearnTransition, Act, SaveState) makes it first, so that the agent sees the steps in
  // the order they were answered.
  absl::Status Learn(Episode& episode);

  // One real update from a transition outside this agent's trials: Q(state, action) towards
  // reward, plus gamma times the bootstrap value of next_state (the rule's, as for a model
  // transition, at epsilon()) unless the transition ended its episode. Counted in
  // counters().real_updates; no planning follows (and prioritized sweeping does not queue the
  // pair). A model-based agent gives the transition to its model first. INVALID_ARGUMENT naming the
  // argument on states of the wrong size or with non-finite values, a non-finite reward or an
  // action outside [0, num_actions); the model's error if it rejects the transition (nothing
  // learned then).
  absl::Status LearnTransition(absl::Span<const double> state, int action, double reward,
                               absl::Span<const double> next_state, Termination termination);

  // Q(state, a) for every action into `values` (num_actions entries), and the greedy action
  // (ties to the smallest index, as EpsilonGreedyAction breaks them) or, with `explore`, the
  // epsilon-greedy one at epsilon(), drawn from the agent's generator (which later trials then
  // continue from). Learns nothing and changes no counter. INVALID_ARGUMENT (naming the
  // argument) on a bad state or a `values` of the wrong size.
  absl::StatusOr<int> Act(absl::Span<const double> state, bool explore, absl::Span<double> values);

  // The agent's learned state as bytes, for a host to store and restore (after a restart, or a
  // snapshot), all of it exact: a magic and format version, the value function's weights
  // (QFunction::SaveWeights), the counters (whose trial count drives the epsilon schedule), the
  // random generator's state, and a subclass' own planning state (prioritized sweeping's
  // queue), sealed by a checksum. Neither the model (a host rebuilds it by replaying the real
  // transitions into mutable_model()) nor the options (restore into an agent built from the same
  // configuration) nor any Episode is in them: trials in progress go on, against the restored
  // values, and a restarted host starts fresh ones. The layout is in td_agent.cc.
  absl::Status SaveState(std::string* out) const;
  // Replaces the learned state with the one SaveState wrote, all or nothing: DATA_LOSS for
  // bytes that are truncated or corrupted, INVALID_ARGUMENT for a checkpoint that does not fit
  // this agent (another format version, a value function of other sizes, planning state of
  // another kind of agent). On error the agent is unchanged.
  absl::Status RestoreState(absl::string_view bytes);

  // A host's say between two model transitions of planning, asked before each one (see
  // PlanningBudget): it may wait there while the host lets readers of the agent in, and false
  // ends the step's planning. Empty (the default): planning spends its whole budget.
  void set_planning_proceed(std::function<bool()> proceed) { proceed_ = std::move(proceed); }

  const QFunction& q_function() const { return *q_; }
  const TdAgentOptions& options() const { return options_; }
  // The exploration rate of the latest trial started on any episode (before the first one: the
  // rate the first will have); Act and LearnTransition explore with it.
  double epsilon() const;

 protected:
  // Arguments already validated (subclasses call CheckArguments in their Create).
  TdAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q);
  static absl::Status CheckArguments(const TdAgentOptions& options, const QFunction* q);

  // The planning hook, called after every real update (and at Start, without a transition) with
  // a budget fresh from options().planning. The default plans nothing.
  virtual absl::Status Plan(const PlanContext& context, PlanningBudget& budget);
  // Called by LearnTransition with its (validated) transition before the update; the default
  // keeps nothing. An error cancels the update.
  virtual absl::Status ObserveTransition(absl::Span<const double> state, int action, double reward,
                                         absl::Span<const double> next_state,
                                         Termination termination);
  // Checkpoints of a subclass' own learned state beyond the value function (prioritized
  // sweeping's queue); the default has none. SavePlanningState appends it to `out`.
  // ParsePlanningState checks what SavePlanningState wrote, changing nothing, and returns the
  // step that installs it (empty: nothing to install): RestoreState runs that step only once
  // every part of the checkpoint has been accepted, and the step cannot fail. The default
  // accepts only empty bytes.
  virtual void SavePlanningState(std::string* out) const;
  virtual absl::StatusOr<absl::AnyInvocable<void()>> ParsePlanningState(absl::string_view bytes);

  // Q(state, action) (encodes `state`).
  double ValueOf(absl::Span<const double> state, int action);
  // The bootstrap value of `state` under the learning rule: Q(s', a') with a' drawn by the
  // epsilon-greedy policy at the current call's epsilon (SARSA) or max_a Q(s', a) (Q-learning).
  double BootstrapValue(absl::Span<const double> state);
  // One model update: Q(state, action) towards `target`; returns delta. Counted in
  // counters().model_updates.
  double ModelUpdateTowards(absl::Span<const double> state, int action, double target);
  // One model update from the transition (state, action) -> (reward, next_state) that ends the
  // trial with probability `termination` in [0, 1]: the target is reward, plus
  // (1 - termination) gamma BootstrapValue(next_state) unless termination is 1 (no bootstrap).
  // Returns delta.
  double ModelUpdate(absl::Span<const double> state, int action, double reward,
                     absl::Span<const double> next_state, double termination);
  // Counts a model answer that was discarded.
  void CountDiscarded() { ++counters_.model_discarded; }

  std::mt19937_64& rng() { return rng_; }

 private:
  absl::Status CheckState(absl::Span<const double> state, const char* field) const;
  // FAILED_PRECONDITION (naming `call`) unless `episode` is in a trial of this agent.
  absl::Status CheckInTrial(const Episode& episode, const char* call) const;
  // The TD target of a real transition: `reward` when terminal, else reward + gamma times the
  // bootstrap value of next_state, whose epsilon-greedy next action goes to *next_action
  // (next_features_ and values_ then hold next_state's encoding and values).
  double Target(double reward, absl::Span<const double> next_state, bool terminal,
                int* next_action);
  // Decides the step of the episode's transition (state, action) -> (reward, next_state): its
  // target and next action, kept in the episode as pending learning (its next action returned).
  int Decide(Episode& episode, double reward, absl::Span<const double> next_state,
             Termination termination, bool trial_continues);
  absl::Status RunPlan(const PlanContext& context);
  // Q(state, action) towards `target` (encodes `state`); returns delta. Counts no update.
  double UpdateTowards(absl::Span<const double> state, int action, double target);
  // Every TD update goes through here: the update, then the refusal count and the Q range of
  // the counters.
  double Apply(const Features& features, int action, double target);

  TdAgentOptions options_;
  std::unique_ptr<QFunction> q_;
  std::mt19937_64 rng_;
  AgentCounters counters_;
  Episode episode_;            // the Agent interface's trial
  double call_epsilon_ = 0.0;  // the exploration rate of the call in progress
  Features next_features_;     // encoding of the state reached (Target's scratch)
  Features plan_features_;     // scratch for model updates
  std::vector<double> values_;
  std::function<bool()> proceed_;  // see set_planning_proceed
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_TD_AGENT_H_
