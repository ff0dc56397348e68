// Environment: the episode loop's view of the controlled system: reset to a start state, apply a
// discrete action for one sampling interval, observe the next state, the reward and whether the
// trial ended in the goal (terminal) or at its step limit (truncated). SimulatedEnvironment puts
// a Dynamics and a Task together; both are borrowed and must outlive it. An environment holds
// the current trial's state: not thread-safe, one per run.
#ifndef DYNAMEM_CORE_RL_ENVIRONMENT_H_
#define DYNAMEM_CORE_RL_ENVIRONMENT_H_

#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/dynamics.h"
#include "core/rl/task.h"

namespace dynamem {

struct StepOutcome {
  double reward = 0.0;
  // The next state lies in the goal: the trial ends and its value is not bootstrapped.
  bool terminal = false;
  // The step limit ended the trial outside the goal: the next state's value still counts.
  bool truncated = false;
  bool ended() const { return terminal || truncated; }
};

class Environment {
 public:
  virtual ~Environment() = default;

  // Starts a trial; `rng` draws the start state for tasks with a random start.
  virtual absl::Status Reset(std::mt19937_64& rng) = 0;
  // Applies action `action` (an index into the task's action set) for one sampling interval.
  // INVALID_ARGUMENT for an index out of range, FAILED_PRECONDITION before Reset or after the
  // trial ended.
  virtual absl::StatusOr<StepOutcome> Step(int action) = 0;
  // The current state (after Reset: the start state; after Step: the state reached).
  virtual absl::Span<const double> state() const = 0;
  virtual int num_actions() const = 0;
  // Steps taken in the current trial.
  virtual int steps() const = 0;
};

class SimulatedEnvironment final : public Environment {
 public:
  // INVALID_ARGUMENT when the dimensions of `dynamics` and `task` differ.
  static absl::StatusOr<SimulatedEnvironment> Create(const Dynamics& dynamics, const Task& task);

  absl::Status Reset(std::mt19937_64& rng) override;
  absl::StatusOr<StepOutcome> Step(int action) override;
  absl::Span<const double> state() const override { return state_; }
  int num_actions() const override { return task_->num_actions(); }
  int steps() const override { return steps_; }

  const Dynamics& dynamics() const { return *dynamics_; }
  const Task& task() const { return *task_; }

 private:
  SimulatedEnvironment(const Dynamics& dynamics, const Task& task);

  const Dynamics* dynamics_;  // borrowed
  const Task* task_;          // borrowed
  std::vector<double> state_;
  std::vector<double> next_;  // scratch for the step, swapped with state_
  int steps_ = 0;
  bool running_ = false;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_ENVIRONMENT_H_
