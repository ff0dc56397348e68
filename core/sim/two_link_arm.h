// TwoLinkArm: the dynamics of the vertical two-link manipulator of thesis Section 3-4-2 (Table 3-1
// parameters), state x = [theta1, theta2, omega1, omega2], input u = [u1, u2] (motor voltages),
// sampled every Ts = 0.05 s. Only the equations of motion live here; a task (start state, reward,
// termination) is a separate layer on top. Immutable after Create: every method is const, pure and
// thread-safe. Noise and random inputs are the caller's, seeded there (see random_input.h).
//
// The equations are the thesis' M(theta) w' + C(theta, w) w + G(theta) = u with one correction:
// the thesis prints C = [b1 - P3 w2 s2, P3 (w1 + w2) s2; P3 w2 s2, b2] (s2 = sin theta2), which
// makes the undamped arm gain or lose energy (dM/dt - 2 C is not skew-symmetric). We use the
// Christoffel form of the source model (Busoniu et al., the same M, G, P1..P3, g1, g2):
//   C = [b1 - P3 w2 s2, -P3 (w1 + w2) s2; P3 w1 s2, b2],
// for which 1/2 w^T M w + V(theta), V = g1 cos theta1 + g2 cos(theta1 + theta2), is conserved when
// b1 = b2 = 0 and u = 0. G = dV/dtheta puts theta = 0 at the upright (unstable) equilibrium.
#ifndef DYNAMEM_CORE_SIM_TWO_LINK_ARM_H_
#define DYNAMEM_CORE_SIM_TWO_LINK_ARM_H_

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/util/angle.h"

namespace dynamem {

// Physical parameters, Table 3-1 of the thesis (SI units).
struct TwoLinkArmParams {
  double g = 9.81;   // gravitational acceleration, m/s^2
  double l1 = 0.4;   // length of the first link, m
  double l2 = 0.4;   // length of the second link, m (enters only the kinematics, not M, C, G)
  double m1 = 1.25;  // mass of the first link, kg
  double m2 = 0.8;   // mass of the second link, kg
  double I1 = 0.07;  // inertia of the first link, kg m^2
  double I2 = 0.04;  // inertia of the second link, kg m^2
  double c1 = 0.2;   // centre of mass of the first link, m
  double c2 = 0.2;   // centre of mass of the second link, m
  double b1 = 0.08;  // damping in the first joint, kg/s
  double b2 = 0.02;  // damping in the second joint, kg/s
};

struct TwoLinkArmOptions {
  TwoLinkArmParams params;
  // Sampling time Ts, s. Default 0.05 (thesis). > 0.
  double sample_time = 0.05;
  // RK4 steps per sampling interval. Default 10 (5 ms steps: the integration error is far below
  // the thesis' output noise). >= 1.
  int substeps = 10;
  // Input limits |u1| <= max_u1, |u2| <= max_u2; Step clips to them. Defaults 1.5 and 1 (thesis).
  double max_u1 = 1.5;
  double max_u2 = 1.0;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class TwoLinkArm {
 public:
  using State = Eigen::Vector4d;  // theta1, theta2 (rad), omega1, omega2 (rad/s)
  using Input = Eigen::Vector2d;  // u1, u2 (V)
  static constexpr int kStateDim = 4;
  static constexpr int kInputDim = 2;

  // INVALID_ARGUMENT when the options do not validate.
  static absl::StatusOr<TwoLinkArm> Create(const TwoLinkArmOptions& options);

  // The next sampled state: `u` clipped to the limits and held for one sampling time, RK4 with
  // `substeps` steps, angles wrapped to [-pi, pi).
  State Step(const State& x, const Input& u) const;

  // dx/dt at (x, u), u as given (not clipped): [omega; M^-1 (u - C omega - G)].
  State Derivative(const State& x, const Input& u) const;

  // The terms of the equations of motion at theta = [theta1, theta2], omega = [omega1, omega2].
  Eigen::Matrix2d MassMatrix(const Eigen::Vector2d& theta) const;
  // Coriolis, centrifugal and damping terms (the damping sits on the diagonal, as in the thesis).
  Eigen::Matrix2d CoriolisMatrix(const Eigen::Vector2d& theta, const Eigen::Vector2d& omega) const;
  Eigen::Vector2d Gravity(const Eigen::Vector2d& theta) const;
  // Kinetic 1/2 w^T M w plus potential V = g1 cos theta1 + g2 cos(theta1 + theta2), J.
  double Energy(const State& x) const;

  // u clipped componentwise to [-max_u, max_u].
  Input ClipInput(const Input& u) const;
  const TwoLinkArmOptions& options() const { return options_; }

 private:
  explicit TwoLinkArm(const TwoLinkArmOptions& options);

  TwoLinkArmOptions options_;
  // The lumped parameters of Section 3-4-2.
  double p1_, p2_, p3_, g1_, g2_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_TWO_LINK_ARM_H_
