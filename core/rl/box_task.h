// BoxTask: a Task given by boxes over the state space, for systems the library does not simulate
// (a host's sessions) and for the textbook tasks of core/sim/: a start box, goal boxes, a safe box
// whose outside is failure (both end the trial), a step limit and, optionally, a known reward
// (a constant per step with its own goal and failure rewards, or the thesis' quadratic LQR cost)
// instead of one the model learns. Immutable after Create: every method is const and thread-safe.
#ifndef DYNAMEM_CORE_RL_BOX_TASK_H_
#define DYNAMEM_CORE_RL_BOX_TASK_H_

#include <optional>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/rl/task.h"

namespace dynamem {

// A closed box lower <= x <= upper per dimension; a bound may be infinite (a half-open or
// unbounded side). Periodic dimensions of the state space are wrapped into it first.
struct StateBox {
  std::vector<double> lower;
  std::vector<double> upper;

  // OK when both have `dim` entries, none NaN, lower[d] <= upper[d]; the message names `field`.
  absl::Status Validate(int dim, absl::string_view field) const;
  // True when `state` (wrapped by `space`) lies in the box.
  bool Contains(const StateSpace& space, absl::Span<const double> state) const;
};

enum class RewardKind {
  // The task does not know the reward (Reward returns 0); the model learns it. Default.
  kLearned,
  // `step` per transition, `goal` for one entering a goal box, `failure` for one leaving the safe
  // box (cart-pole's 0 / -1, mountain car's -1 per step).
  kConstant,
  // -(sum_i q_i s'_i^2 + sum_j r_j u_j^2) on the state reached (the thesis' LQR form, as the
  // pendulum charges it), plus the goal or failure reward when given.
  kQuadratic,
};

struct KnownReward {
  RewardKind kind = RewardKind::kLearned;
  // kConstant: the reward of an ordinary step. Default 0. Finite.
  double step = 0.0;
  // The reward of a transition into a goal box / out of the safe box; unset: the step's reward
  // (kConstant) or the quadratic cost (kQuadratic). Finite.
  std::optional<double> goal;
  std::optional<double> failure;
  // kQuadratic: diagonal weights, one per state dimension and one per action input. Each >= 0.
  std::vector<double> state_weights;
  std::vector<double> action_weights;

  // Checks every field against the dimensions; the message names the field.
  absl::Status Validate(int state_dim, int action_dim) const;
};

// `reward`'s value for a transition by the action of input vector `u` into `next_state`, given
// whether next_state lies in a goal box and outside the safe box (the failure reward first):
// what BoxTask and RemoteTask charge. 0 for RewardKind::kLearned. `reward` is valid for `space`
// and u (asserted).
double ChargeKnownReward(const KnownReward& reward, const StateSpace& space,
                         absl::Span<const double> u, absl::Span<const double> next_state,
                         bool in_goal, bool failure);

// `reward`'s goal reward for Ending::kGoal, its failure reward for kFailure, when declared (what
// BoxTask and RemoteTask give as Task::EndingReward); nullopt otherwise and for kLearned.
std::optional<double> DeclaredEndingReward(const KnownReward& reward, Ending ending);

struct BoxTaskOptions {
  StateSpace space;  // required (StateSpace::Validate)
  // The discrete actions, one input vector each: required, >= 1, all of one length >= 1, finite.
  std::vector<std::vector<double>> actions;
  // Start states uniform in this box (lower == upper: a fixed start); empty: the middle of the
  // state space. Finite bounds.
  StateBox start;
  // Entering any goal box ends the trial (a success). Default none.
  std::vector<StateBox> goals;
  // Leaving this box ends the trial (a failure); empty (default): no failure region.
  StateBox safe;
  // Step limit of a trial. Default 1000. >= 1.
  int max_steps = 1000;
  KnownReward reward;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class BoxTask final : public Task {
 public:
  static absl::StatusOr<BoxTask> Create(const BoxTaskOptions& options);

  void Start(std::mt19937_64& rng, absl::Span<double> state) const override;
  // The known reward of the transition (0 for RewardKind::kLearned).
  double Reward(absl::Span<const double> state, int action,
                absl::Span<const double> next_state) const override;
  // In a goal box or outside the safe box.
  bool IsTerminal(absl::Span<const double> state) const override;
  std::optional<double> EndingReward(Ending ending) const override {
    return DeclaredEndingReward(options_.reward, ending);
  }
  bool InGoal(absl::Span<const double> state) const;
  bool IsFailure(absl::Span<const double> state) const;
  // True unless the reward is RewardKind::kLearned: a model of this task should use Reward
  // (LearnedModelOptions::known_reward) rather than predict it.
  bool reward_known() const { return options_.reward.kind != RewardKind::kLearned; }

  const BoxTaskOptions& options() const { return options_; }

 private:
  explicit BoxTask(const BoxTaskOptions& options);

  BoxTaskOptions options_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_BOX_TASK_H_
