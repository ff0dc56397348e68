// Task: what the learner is asked to do with a Dynamics: the start state, the reward of a
// transition, the goal (terminal states), the step limit of a trial and the discrete action set,
// plus the state space (bounds, periodic dimensions) that tile coding and random Dyna planning
// need. Tasks are immutable after construction: every method is const and thread-safe.
#ifndef DYNAMEM_CORE_RL_TASK_H_
#define DYNAMEM_CORE_RL_TASK_H_

#include <optional>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "core/rl/transition.h"

namespace dynamem {

// A box of states. A periodic dimension wraps with period upper - lower (an angle in
// [-pi, pi)); the others are closed intervals [lower, upper].
struct StateSpace {
  std::vector<double> lower;
  std::vector<double> upper;
  // One flag per dimension; empty means no periodic dimension.
  std::vector<bool> periodic;

  int dim() const { return static_cast<int>(lower.size()); }
  bool is_periodic(int d) const { return !periodic.empty() && periodic[d]; }
  // x wrapped into [lower[d], upper[d]) when dimension d is periodic, else x itself.
  double Wrap(int d, double x) const;

  // OK when lower and upper have the same length >= 1, every lower < upper (finite), and periodic
  // is empty or has one entry per dimension; the message names the field and index.
  absl::Status Validate() const;
};

// Writes a state drawn uniformly from `space` into `state` (space.dim() entries, asserted): the
// random state of Dyna's planning step.
void SampleUniformState(const StateSpace& space, std::mt19937_64& rng, absl::Span<double> state);

class Task {
 public:
  virtual ~Task() = default;

  // Writes the start state of a trial into `state` (state_dim entries). Tasks with a fixed start
  // ignore `rng`.
  virtual void Start(std::mt19937_64& rng, absl::Span<double> state) const = 0;
  // The reward of the transition state --action--> next_state (the r_{t+1} of thesis Sec. 2-2).
  virtual double Reward(absl::Span<const double> state, int action,
                        absl::Span<const double> next_state) const = 0;
  // True when `state` lies in the goal: a trial ends on entering it, without bootstrapping.
  virtual bool IsTerminal(absl::Span<const double> state) const = 0;
  // The reward the task declares for a transition that ended its episode in a goal
  // (Ending::kGoal) or by a failure (kFailure), as a robot reports them; nullopt (default)
  // when it declares none, or for Ending::kUnsaid: the transition's own reward stands.
  virtual std::optional<double> EndingReward(Ending ending) const { return std::nullopt; }

  const StateSpace& state_space() const { return state_space_; }
  int state_dim() const { return state_space_.dim(); }
  int num_actions() const { return static_cast<int>(actions_.size()) / action_dim_; }
  int action_dim() const { return action_dim_; }
  // The input vector of discrete action `index` in [0, num_actions()) (asserted).
  absl::Span<const double> action(int index) const;
  // A trial that has not reached the goal after this many steps is truncated.
  int max_steps() const { return max_steps_; }

 protected:
  // `actions` holds num_actions rows of action_dim inputs each. The subclass validates its options
  // (and so these arguments) before constructing.
  Task(StateSpace state_space, const std::vector<std::vector<double>>& actions, int max_steps);

 private:
  StateSpace state_space_;
  int action_dim_;
  std::vector<double> actions_;  // row-major, num_actions x action_dim
  int max_steps_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_TASK_H_
