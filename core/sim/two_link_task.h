// The two-link manipulator of thesis Section 3-4-2 as a learning task (Appendix C): Dynamics
// over the existing TwoLinkArm equations and a Task that asks to drive the arm to x = 0 (both
// links upright, at rest) with the box reward +10 in the goal and -1 elsewhere. Both are
// immutable after Create: const and thread-safe.
//
// Choices the thesis leaves open, documented here:
// - Actions: the 9 torque pairs {-1.5, 0, 1.5} x {-1, 0, 1} (the arm's input limits and zero,
//   the pendulum's three-level scheme per joint), index = 3 * i1 + i2.
// - Velocities are clipped to [-2 pi, 2 pi] rad/s at each sample (the domain of the source
//   model's Q-iteration study, Busoniu et al.), so the state space is a bounded box for tile
//   coding, grids and random planning states; angles wrap to [-pi, pi).
// - Goal: |theta_i| < 10 deg and |omega_i| < 0.3 rad/s for both joints, the pendulum's goal
//   region per joint. The reward is of the state reached (the +10 is earned on entering).
// - Start [pi, 0, 0, 0] (hanging at rest) and a limit of 200 steps (10 s at Ts = 0.05 s).
#ifndef DYNAMEM_CORE_SIM_TWO_LINK_TASK_H_
#define DYNAMEM_CORE_SIM_TWO_LINK_TASK_H_

#include <cmath>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/dynamics.h"
#include "core/rl/task.h"
#include "core/sim/two_link_arm.h"

namespace dynamem {

inline constexpr double kTwoLinkMaxVelocity = 2.0 * M_PI;

struct TwoLinkDynamicsOptions {
  TwoLinkArmOptions arm;
  // |omega_i| is clipped to this after each sample. Default 2 pi. > 0.
  double max_velocity = kTwoLinkMaxVelocity;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class TwoLinkDynamics final : public Dynamics {
 public:
  static absl::StatusOr<TwoLinkDynamics> Create(const TwoLinkDynamicsOptions& options = {});

  int state_dim() const override { return TwoLinkArm::kStateDim; }
  int action_dim() const override { return TwoLinkArm::kInputDim; }
  double sample_time() const override { return arm_.options().sample_time; }
  // TwoLinkArm::Step (inputs clipped to the arm's limits, angles wrapped), velocities clipped.
  absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                    absl::Span<double> next_state) const override;
  // RK4 over -Ts with the same substeps, wrapped and clipped like Step.
  absl::Status StepBackward(absl::Span<const double> next_state, absl::Span<const double> action,
                            absl::Span<double> state) const override;

  const TwoLinkArm& arm() const { return arm_; }

 private:
  TwoLinkDynamics(TwoLinkArm arm, double max_velocity)
      : arm_(std::move(arm)), max_velocity_(max_velocity) {}
  void Finish(const TwoLinkArm::State& x, absl::Span<double> out) const;

  TwoLinkArm arm_;
  double max_velocity_;
};

struct TwoLinkTaskOptions {
  // Torque levels of joint 1 and joint 2; the action set is their product. Non-empty, finite.
  std::vector<double> torques1 = {-1.5, 0.0, 1.5};
  std::vector<double> torques2 = {-1.0, 0.0, 1.0};
  // Start state [theta1, theta2, omega1, omega2]. Default hanging at rest.
  std::vector<double> start = {M_PI, 0.0, 0.0, 0.0};
  // Goal |theta_i| < goal_theta and |omega_i| < goal_omega (strict). Defaults 10 deg, 0.3. > 0.
  double goal_theta = 10.0 * M_PI / 180.0;
  double goal_omega = 0.3;
  // Rewards on reaching a goal state and elsewhere. Defaults +10 and -1 (Appendix C).
  double goal_reward = 10.0;
  double step_reward = -1.0;
  // Whether entering the goal ends the trial. Default true (on-line learning); false makes the
  // goal an ordinary rewarding region, as in Q-iteration over the whole state space.
  bool goal_is_terminal = true;
  // Step limit of a trial. Default 200 (10 s). >= 1.
  int max_steps = 200;
  // The velocity bound of the state space. Default 2 pi, TwoLinkDynamicsOptions' limit. > 0.
  double max_velocity = kTwoLinkMaxVelocity;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class TwoLinkTask final : public Task {
 public:
  static absl::StatusOr<TwoLinkTask> Create(const TwoLinkTaskOptions& options = {});

  void Start(std::mt19937_64& rng, absl::Span<double> state) const override;
  // goal_reward when `next_state` is in the goal region, step_reward elsewhere.
  double Reward(absl::Span<const double> state, int action,
                absl::Span<const double> next_state) const override;
  // In the goal region, when goal_is_terminal.
  bool IsTerminal(absl::Span<const double> state) const override;
  bool InGoal(absl::Span<const double> state) const;

  const TwoLinkTaskOptions& options() const { return options_; }

 private:
  explicit TwoLinkTask(const TwoLinkTaskOptions& options);

  TwoLinkTaskOptions options_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_TWO_LINK_TASK_H_
