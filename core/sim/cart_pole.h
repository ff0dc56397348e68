// The cart-pole of Barto, Sutton & Anderson (1983) as Dynamics and a BoxTask: a pole hinged on a
// cart that a force of +-F pushes along a track; the task is to keep the pole up and the cart on
// the track, and a trial ends in failure when either leaves its bounds. State x = [x, xdot,
// theta, thetadot] (m, m/s, rad from upright, rad/s; theta > 0 leans towards +x); input F in N,
// held over tau = 0.02 s. Immutable after Create: const, pure and thread-safe.
//
//   theta'' = (g sin(theta) - cos(theta) (F + m l theta'^2 sin(theta)) / M)
//             / (l (4/3 - m cos^2(theta) / M))
//   x''     = (F + m l (theta'^2 sin(theta) - theta'' cos(theta))) / M,     M = m_c + m
//
// (the frictionless equations of the 1983 paper, l the pole's half length), integrated by RK4
// with `substeps` steps per sample rather than the paper's Euler step. With F = 0 they conserve
// the energy and the horizontal momentum that Energy and Momentum return.
#ifndef DYNAMEM_CORE_SIM_CART_POLE_H_
#define DYNAMEM_CORE_SIM_CART_POLE_H_

#include <cmath>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/box_task.h"
#include "core/rl/dynamics.h"

namespace dynamem {

struct CartPoleOptions {
  double gravity = 9.8;       // m/s^2
  double cart_mass = 1.0;     // kg
  double pole_mass = 0.1;     // kg
  double half_length = 0.5;   // m, pivot to the pole's centre of mass
  double sample_time = 0.02;  // s, > 0
  int substeps = 2;           // RK4 steps per sample, >= 1

  // Checks every field (masses, length, gravity and sample_time finite and > 0); the message
  // names the field.
  absl::Status Validate() const;
};

class CartPoleDynamics final : public Dynamics {
 public:
  static absl::StatusOr<CartPoleDynamics> Create(const CartPoleOptions& options = {});

  int state_dim() const override { return 4; }
  int action_dim() const override { return 1; }
  double sample_time() const override { return options_.sample_time; }
  absl::Status Step(absl::Span<const double> state, absl::Span<const double> action,
                    absl::Span<double> next_state) const override;

  // (x'', theta'') at `state` under force `force`.
  void Accelerations(absl::Span<const double> state, double force, double* x_acc,
                     double* theta_acc) const;
  // 1/2 M xdot^2 + m l cos(theta) xdot thetadot + 2/3 m l^2 thetadot^2 + m g l cos(theta).
  double Energy(absl::Span<const double> state) const;
  // M xdot + m l cos(theta) thetadot.
  double Momentum(absl::Span<const double> state) const;
  const CartPoleOptions& options() const { return options_; }

 private:
  explicit CartPoleDynamics(const CartPoleOptions& options) : options_(options) {}

  CartPoleOptions options_;
};

struct CartPoleTaskOptions {
  // The two forces, N. Default 10 (the 1983 paper's +-10 N). > 0.
  double force = 10.0;
  // Failure: |x| > track or |theta| > max_angle. Defaults 2.4 m and 12 degrees. Each > 0.
  double track = 2.4;
  double max_angle = 12.0 * M_PI / 180.0;
  // The velocity bounds of the state space (tile coding; not a failure). Defaults 3 m/s and
  // 3.5 rad/s. Each > 0.
  double max_speed = 3.0;
  double max_angular_speed = 3.5;
  // Start uniform in [-start, start] in every dimension. Default 0.05. >= 0.
  double start = 0.05;
  // Step limit (a success when reached). Default 500 (10 s). >= 1.
  int max_steps = 500;
  // The reward: 0 per step and -1 on failure, so every return lies in [-1, 0].
};

// The balancing task: a BoxTask with the safe box |x| <= track, |theta| <= max_angle and a
// known constant reward (KnownReward: step 0, failure -1). INVALID_ARGUMENT naming the field.
absl::StatusOr<BoxTask> MakeCartPoleTask(const CartPoleTaskOptions& options = {});

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_CART_POLE_H_
