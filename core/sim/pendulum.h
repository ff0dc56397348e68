// The DCSC inverted pendulum of thesis Section 4-2 as Dynamics (eq. 4-1) and Task (swing-up
// with the LQR reward). State x = [theta, omega]: theta = 0 upright, wrapped to [-pi, pi);
// omega clipped to [-max_velocity, max_velocity]; input u in V, held over Ts = 0.03 s.
// Both classes are immutable after Create: const, pure and thread-safe.
//
//   J omega' = m g l sin(theta) - (b + Kt^2 / KR) omega + (Kt / KR) u            (4-1)
//
// Parameters: Table 4-1 as printed is not self-consistent (with Kt = 5.36 Nm/A the motor's
// torque 5.36 / 9.5 * 3 = 1.69 Nm lifts the 0.1 kg, 0.1 m mass (0.098 Nm) directly and there is
// no swing-up, contradicting the text). The defaults are the DCSC setup's published values, for
// which gravity's largest torque m g l = 0.0227 Nm exceeds the motor's (Kt / KR) 3 V = 0.0169 Nm,
// so the pendulum must rock to build up energy; the printed table is PendulumParams::Table41().
//
// Integration: classical RK4 (core/sim/integrator.h) with `substeps` equal steps per sampling
// interval, the input held (zero-order hold), then theta wrapped and omega clipped at the sample
// instant. Measured along a fast swing (omega up to 20 rad/s, bang-bang input) against a
// 1000-substep reference, the largest error of one sample is 2e-3 with 1 substep (h = 30 ms,
// h sqrt(m g l / J) = 0.33), 1e-4 with 2, 2e-6 with 5 and 1e-7 with 10 (rad, rad/s). The default
// of 5 substeps (6 ms) stays three orders of magnitude below the tile coding's resolution
// (0.01 rad, 0.1 rad/s) at 20 evaluations of eq. (4-1) per sample.
#ifndef DYNAMEM_CORE_SIM_PENDULUM_H_
#define DYNAMEM_CORE_SIM_PENDULUM_H_

#include <cmath>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/dynamics.h"
#include "core/rl/task.h"

namespace dynamem {

// Physical parameters (SI units); defaults the DCSC setup's.
struct PendulumParams {
  double J = 1.91e-4;  // pendulum inertia, kg m^2
  double m = 0.055;    // pendulum mass, kg
  double g = 9.81;     // gravitational acceleration, m/s^2
  double l = 0.042;    // distance of the mass from the axis, m
  double b = 3e-6;     // viscous damping, Nm s/rad
  double Kt = 0.0536;  // torque constant, Nm/A
  double KR = 9.5;     // rotor resistance, Ohm

  // Table 4-1 exactly as printed in the thesis (m = 0.1, l = 0.1, b = 0.01, Kt = 5.36): a
  // named variant for comparison, not a swing-up task.
  static PendulumParams Table41();
};

// The velocity limit of Section 4-2, rad/s.
inline constexpr double kPendulumMaxVelocity = 10.0 * M_PI;

struct PendulumOptions {
  PendulumParams params;
  // Sampling time Ts, s. Default 0.03 (thesis). > 0.
  double sample_time = 0.03;
  // RK4 steps per sampling interval (see the header comment). Default 5. >= 1.
  int substeps = 5;
  // |omega| is clipped to this after each sample. Default 10 pi (thesis). > 0.
  double max_velocity = kPendulumMaxVelocity;
  // Include the motor's back-EMF damping Kt^2 / KR. Default true; false (with params.b = 0)
  // makes the free pendulum conservative, for checking the integration against its energy.
  bool back_emf = true;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class PendulumDynamics final : public Dynamics {
 public:
  static absl::StatusOr<PendulumDynamics> Create(const PendulumOptions& options = {});

  int state_dim() const override { return 2; }
  int action_dim() const override { return 1; }
  double sample_time() const override { return options_.sample_time; }
  absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                    absl::Span<double> next_state) const override;
  // RK4 over -Ts from `next_state`, then wrapped and clipped like Step. Exact up to the
  // integration error except where Step's clipping of omega acted.
  absl::Status StepBackward(absl::Span<const double> next_state, absl::Span<const double> action,
                            absl::Span<double> state) const override;

  // omegadot at (theta, omega) under u (V): eq. (4-1).
  double Acceleration(double theta, double omega, double u) const;
  // 1/2 J omega^2 + m g l cos(theta): conserved when b = 0, back_emf = false and u = 0.
  double Energy(double theta, double omega) const;
  const PendulumOptions& options() const { return options_; }

 private:
  explicit PendulumDynamics(const PendulumOptions& options);
  void Integrate(absl::Span<const double> from, double u, double duration,
                 absl::Span<double> to) const;

  PendulumOptions options_;
  double gravity_;     // m g l / J
  double damping_;     // (b + Kt^2 / KR) / J, or b / J without back-EMF
  double input_gain_;  // Kt / (KR J)
};

// Where the LQR reward is evaluated (see PendulumTaskOptions::reward_state).
enum class PendulumRewardState {
  kReached,  // rho(theta_{k+1}, omega_{k+1}, u_k)
  kLeft,     // rho(theta_k, omega_k, u_k)
};

struct PendulumTaskOptions {
  // The discrete action set, V. Default {-3, 0, 3} (thesis). Non-empty, finite.
  std::vector<double> voltages = {-3.0, 0.0, 3.0};
  // Start state. Default [pi, 0]: hanging down at rest (thesis).
  double start_theta = M_PI;
  double start_omega = 0.0;
  // Reward -(q_theta theta^2 + q_omega omega^2 + r_u u^2). Defaults Q_lq = diag(5, 0.1),
  // R_lq = 0.01 (Section 4-2-1). Each >= 0, finite.
  double q_theta = 5.0;
  double q_omega = 0.1;
  double r_u = 0.01;
  // Default kReached: the reward of a transition is charged on the state it reaches. The
  // thesis writes rho(theta, omega, u) without time indices; we read it as the r_{t+1} "for
  // getting from state s to s' after taking action a" of its MDP definition (Section 2-2),
  // because (1) the smooth reward replaces the box reward of Section 4-2-1, whose +10 can only
  // be of the state reached (the trial stops on entering the goal), and the thesis keeps that
  // stopping rule, reporting it "made no difference"; (2) TU Delft's GRL swing-up task for this
  // pendulum charges -5 theta'^2 - 0.1 omega'^2 on the next state. kLeft is the other reading.
  PendulumRewardState reward_state = PendulumRewardState::kReached;
  // Goal region |theta| < goal_theta and |omega| < goal_omega (strict). Defaults 10 deg and
  // 0.3 rad/s (thesis). Each > 0.
  double goal_theta = 10.0 * M_PI / 180.0;
  double goal_omega = 0.3;
  // Step limit of a trial. Default 100 (3 s, thesis). >= 1.
  int max_steps = 100;
  // The omega bound of the state space (tile coding, random planning states). Default 10 pi,
  // PendulumOptions' clipping limit. > 0.
  double max_velocity = kPendulumMaxVelocity;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class PendulumTask final : public Task {
 public:
  static absl::StatusOr<PendulumTask> Create(const PendulumTaskOptions& options = {});

  void Start(std::mt19937_64& rng, absl::Span<double> state) const override;
  double Reward(absl::Span<const double> state, int action,
                absl::Span<const double> next_state) const override;
  bool IsTerminal(absl::Span<const double> state) const override;

  const PendulumTaskOptions& options() const { return options_; }

 private:
  explicit PendulumTask(const PendulumTaskOptions& options);

  PendulumTaskOptions options_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_PENDULUM_H_
