// LearnedModel: the LLR Model of the model-learning agents (thesis Section 4-3): a
// TransitionModel over every real transition, answering the forward (s, a) -> (s', r) with K = 5
// neighbours and the lead-ins of Algorithm 5 through the inverse (s', a) -> s model, each held to
// the interval limit of Section 4-3-1. The agent knows neither the dynamics nor the reward: the
// reward is predicted by the model (the known reward function is an option, and so is clamping
// a predicted reward to the range observed); the goal test on a predicted state is the task's,
// and optionally also the share of the neighbours whose transition ended the trial (a failure
// the task does not describe). A transition that is already stored bit for bit is not stored
// again (see Observe).
// Borrows the task (it must outlive the model); owns its TransitionModel. Thread safety: Observe,
// DeferIndexing and IndexDeferred need exclusive access; Predict and LeadIns may run concurrently
// (per-thread scratch).
#ifndef DYNAMEM_CORE_RL_LEARNED_MODEL_H_
#define DYNAMEM_CORE_RL_LEARNED_MODEL_H_

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/memory/memory.h"
#include "core/memory/metric.h"
#include "core/model/student_t.h"
#include "core/model/transition_model.h"
#include "core/rl/model.h"
#include "core/rl/task.h"

namespace dynamem {

struct LearnedModelOptions {
  // Neighbours per LLR fit. Default 5 (thesis Section 4-3). [3, 4096].
  int k = 5;
  // Confidence level of the prediction intervals. Default 0.95. In (0, 1).
  double confidence = 0.95;
  // Interval limit per state dimension (the thesis' [delta_theta, delta_omega]): a forward answer
  // or a lead-in is discarded when the interval of any state dimension exceeds it. Empty means no
  // limit; otherwise one entry >= 0 per state dimension (infinity allowed).
  std::vector<double> interval_limit;
  // Interval limit of the predicted reward. Default infinity: the thesis limits states only.
  // >= 0.
  double reward_interval_limit = std::numeric_limits<double>::infinity();
  // Interval limit of the termination probability (learn_termination): an answer or a lead-in
  // whose TerminationInterval exceeds it is discarded. Default infinity. >= 0.
  double termination_interval_limit = std::numeric_limits<double>::infinity();
  // False (default): the reward of a model transition is the model's prediction. True: the task's
  // reward function of (s, a, predicted s'), with learn_termination blended with the rewards of
  // the neighbours that ended their trial (see KnownReward).
  bool known_reward = false;
  // Distance over [s, u] (u the action's input vector). Default the unscaled 1-norm on
  // [theta, omega, u], as in the thesis; the action's spacing (3 V for the pendulum) then keeps
  // neighbours of other actions away. The task's periodic state dimensions wrap in the distance
  // and in the predicted state.
  Norm norm = Norm::kL1;
  // Scale factors of the state and action parts; empty means 1 (unscaled).
  std::vector<double> state_scales;
  std::vector<double> action_scales;
  // Stored transitions, FIFO eviction; 0 (default) keeps every transition, as the thesis does.
  size_t capacity = 0;
  SearchStrategy search = SearchStrategy::kAuto;
  // PRESS outlier rejection in the forward and lead-in fits (LlrOptions::reject_outliers, with
  // the threshold read by the default OutlierRule). Default off, as in the thesis' agents.
  bool reject_outliers = false;
  double outlier_threshold = 1.96;
  // True (default): keep the inverse memory that answers LeadIns (prioritized sweeping, a host's
  // lead-in queries). False: forward answers only, enough for Dyna and Look-Ahead Dyna, with
  // half the memory and insert work; LeadIns is then FAILED_PRECONDITION.
  bool lead_ins = true;
  // False (default, the thesis): a predicted state ends the trial when the task says so. True:
  // the termination probability of an answer (ModelAnswer::termination_probability,
  // ModelLeadIn::termination_probability) is the share of the K neighbours of its fit that ended
  // their trial (each stored transition keeps the `terminal` of Observe), and planning bootstraps
  // on (1 - p) of the next value, so that it does not bootstrap past a failure the task cannot
  // test (a host's robot reports failures the server knows nothing of).
  bool learn_termination = false;
  // False (default, the thesis): a predicted reward is the fit's, extrapolation included. True:
  // clamped to [the least, the largest] reward observed so far, so that a fit across a reward
  // step (0 beside a failure's -1) cannot invent rewards outside the task's range.
  bool clamp_reward = false;
};

// The forward answer in full, for a host's queries: the LLR prediction over [s', r] as fitted,
// the reward as the agents use it (clamped, or the known one) and the termination probability.
struct ForwardAnswer {
  Prediction prediction;
  double reward = 0.0;
  double termination_probability = 0.0;
  double termination_interval = 0.0;  // TerminationInterval of termination_probability
  // The shares of the K neighbours whose transition ended in a goal / by a failure, as their
  // robot said (Ending; 0 without learn_termination). Unsaid endings count in neither.
  double goal_share = 0.0;
  double failure_share = 0.0;
};

// A lead-in in full, for a host's queries: the lead-in state's LLR prediction and the reward of
// the transition lead-in --action--> target (the forward fit over the same neighbours, clamped,
// or the known reward, whose interval is 0); reward_answered is false when that fit failed.
struct LeadInAnswer {
  int action = 0;
  Prediction state;
  bool reward_answered = false;
  double reward = 0.0;
  double reward_interval = 0.0;
  double termination_probability = 0.0;
  double termination_interval = 0.0;
  double goal_share = 0.0;  // as ForwardAnswer's
  double failure_share = 0.0;
};

// The failed_output index that names the termination probability in a described answer (one
// past the forward model's [s', r] outputs).
constexpr int TerminationOutput(int state_dim) { return state_dim + 1; }

class LearnedModel final : public Model {
 public:
  // INVALID_ARGUMENT (naming the field) when the options do not fit the task.
  static absl::StatusOr<std::unique_ptr<LearnedModel>> Create(const Task& task,
                                                              const LearnedModelOptions& options);

  // Stores the real transition with its termination (whether it ended the episode and how; read
  // only with learn_termination), unless the identical transition is stored already (its
  // termination is then not compared). A converged
  // policy on a deterministic system with a fixed start repeats its trajectory exactly, and K
  // copies of one sample leave the LLR fit without a slope (core/model/linear_fit.h: identical or
  // too few distinct inputs are degenerate): without this rule LA Dyna lost about 90% of its
  // look-aheads along the learned trajectory. An exact repeat carries no information about a
  // deterministic system.
  absl::Status Observe(absl::Span<const double> state, int action, double reward,
                       absl::Span<const double> next_state, Termination termination) override;
  // Bulk loading (a host replaying its stored transitions): Observe calls between DeferIndexing
  // and IndexDeferred store, number, evict and skip repeats exactly as always, but the kd-trees
  // are built once at IndexDeferred instead of growing with every transition
  // (TransitionModel::DeferIndexing), so the model then answers exactly as one filled by Observe
  // alone. Predict and LeadIns in between are exact but scan the memories linearly.
  void DeferIndexing() { transitions_->DeferIndexing(); }
  void IndexDeferred() { transitions_->IndexDeferred(); }
  // Bulk loading from a log whose older part is gone (the server's compaction): counts
  // `repeats` observed transitions as repeats and widens the observed reward range to
  // [reward_min, reward_max], as observing the transitions no longer replayed did. Stores nothing.
  void RestoreObserved(int64_t repeats, double reward_min, double reward_max) {
    repeats_ += repeats;
    reward_min_ = std::min(reward_min_, reward_min);
    reward_max_ = std::max(reward_max_, reward_max);
  }
  // accepted = false while fewer than K transitions are stored, when the fit is degenerate, or when
  // an interval exceeds its limit.
  absl::StatusOr<ModelAnswer> Predict(absl::Span<const double> state, int action,
                                      absl::Span<double> next_state) const override;
  // Algorithm 5: per action a, s-bar from the inverse model at [target, a], accepted when every
  // state interval is within the limit and the reward of s-bar --a--> target can be given: the
  // forward model's reward fit at (s-bar, a) over the K transitions s-bar was regressed from
  // (its reward interval within reward_interval_limit; the forward state intervals are not
  // checked again), or the task's reward with known_reward. Each lead-in thus costs one search
  // and one or two LLR fits.
  bool answers_lead_ins() const override { return transitions_->has_lead_ins(); }
  absl::Status LeadIns(absl::Span<const double> target,
                       std::vector<ModelLeadIn>* lead_ins) const override;
  // A stored transition's start state, each stored transition equally likely.
  bool SampleVisitedState(std::mt19937_64& rng, absl::Span<double> state) const override;

  // Predict and LeadIns with everything the fits say, for a host (its Predict and LeadIn
  // calls): INVALID_ARGUMENT on a bad action or state, FAILED_PRECONDITION for lead-ins
  // without the lead-in memory.
  absl::StatusOr<ForwardAnswer> Describe(absl::Span<const double> state, int action) const;
  absl::StatusOr<std::vector<LeadInAnswer>> DescribeLeadIns(absl::Span<const double> target) const;

  const TransitionModel& transitions() const { return *transitions_; }
  size_t size() const { return transitions_->size(); }
  // Real transitions not stored because the identical one was.
  int64_t repeats() const { return repeats_; }
  // The least and the largest reward observed (infinite before the first).
  double reward_min() const { return reward_min_; }
  double reward_max() const { return reward_max_; }

 private:
  LearnedModel(const Task& task, const LearnedModelOptions& options,
               std::unique_ptr<TransitionModel> transitions);
  absl::Status CheckAction(int action) const;
  // [state, input vector of `action`] into `query` (resized).
  void Query(absl::Span<const double> state, int action, std::vector<double>* query) const;
  // A predicted reward as the agents use it: clamped with clamp_reward.
  double Clamped(double reward) const;
  // With known_reward: the task's reward of state --action--> next_state for the part 1 - share
  // of the transition that goes on, the mean reward of the terminal `neighbors` for the `share`
  // the model predicts to end the trial (the task's reward is that of a step that goes on): each
  // terminal neighbour's Task::EndingReward for its ending when the task declares one, else its
  // own observed reward.
  double KnownReward(absl::Span<const double> state, int action,
                     absl::Span<const double> next_state, absl::Span<const SampleId> neighbors,
                     double share) const;
  // The share of `neighbors` whose transition ended the trial (0 without learn_termination).
  double TerminationShare(absl::Span<const SampleId> neighbors) const;
  // The half-width of the interval of a termination share p over n neighbours, the mean of n
  // 0/1 values, at options().confidence: t_{n-1} sqrt(p (1 - p) / (n - 1)) (its sample
  // standard deviation over sqrt(n)); 0 when p is 0 or 1 or n < 2.
  double TerminationInterval(double share, size_t n) const;
  // An accepted `prediction` whose termination interval exceeds its limit becomes
  // kIntervalTooWide with failed_output kTerminationOutput.
  void LimitTermination(double interval, Prediction* prediction) const;
  // The share of `neighbors` whose transition ended with `ending` (0 without learn_termination).
  double EndingShare(absl::Span<const SampleId> neighbors, Ending ending) const;
  // The forward reward fit at (lead_in, action) over the transitions whose ids are `neighbors`
  // (those the lead-in was regressed from) into *reward and *interval; false when it has no
  // answer. Saves the second search of a lead-in.
  absl::StatusOr<bool> LeadInReward(absl::Span<const double> lead_in, int action,
                                    absl::Span<const SampleId> neighbors, double* reward,
                                    double* interval) const;

  // The exact-repeat check: the stored transitions' ids in a hash set, found by a hash of the
  // transition [s, action index, r, s'] and told apart by comparing its values with those the
  // forward memory holds ([s, u] -> [s', r]) and its action index, so that no copy of a
  // transition is kept. Values compare with ==, element by element, as vectors of doubles do (0.0
  // equals -0.0, so both hash alike). A transition with wrong lengths is never a repeat
  // (AddTransition rejects it).
  struct Candidate;   // an observed transition and its hash, looked up in stored_
  struct StoredKey {  // what the forward memory does not hold of a stored transition
    uint64_t hash;
    int action;
    bool terminal;
    Ending ending;  // kUnsaid unless terminal
  };
  struct KeyHash {
    using is_transparent = void;
    const LearnedModel* model;
    size_t operator()(SampleId id) const;
    size_t operator()(const Candidate& c) const;
  };
  struct KeyEq {
    using is_transparent = void;
    const LearnedModel* model;
    bool operator()(SampleId a, SampleId b) const { return a == b; }
    bool operator()(SampleId id, const Candidate& c) const;
    bool operator()(const Candidate& c, SampleId id) const { return (*this)(id, c); }
  };
  static uint64_t HashOf(absl::Span<const double> state, int action, double reward,
                         absl::Span<const double> next_state);
  const StoredKey& stored_key(SampleId id) const { return stored_keys_[id - first_stored_id_]; }

  const Task* task_;  // borrowed
  LearnedModelOptions options_;
  std::unique_ptr<TransitionModel> transitions_;
  // Per stored id, oldest first: ids [first_stored_id_, first_stored_id_ + size()), which is
  // every id the model holds (ids are consecutive and evicted oldest first).
  std::deque<StoredKey> stored_keys_;
  SampleId first_stored_id_ = 0;
  absl::flat_hash_set<SampleId, KeyHash, KeyEq> stored_;
  std::vector<SampleId> evicted_;
  int64_t repeats_ = 0;
  double reward_min_ = std::numeric_limits<double>::infinity();
  double reward_max_ = -std::numeric_limits<double>::infinity();
  StudentTTable termination_t_;  // t quantiles for TerminationInterval, dof [1, k]
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_LEARNED_MODEL_H_
