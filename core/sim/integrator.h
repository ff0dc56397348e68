// Fixed-step fourth-order Runge-Kutta integration of x' = f(x, u), the input held constant over
// the interval (zero-order hold, as a sampled controller applies it). Header-only and pure: the
// caller owns the state; thread-safe as long as `f` is.
#ifndef DYNAMEM_CORE_SIM_INTEGRATOR_H_
#define DYNAMEM_CORE_SIM_INTEGRATOR_H_

#include <cassert>

namespace dynamem {

// One classical RK4 step of length h. State is an Eigen vector (or any type with + and scalar *);
// f(x, u) returns dx/dt as a State. The explicit State(...) conversions evaluate Eigen
// expressions once instead of re-evaluating them inside f.
template <typename State, typename Input, typename Derivative>
State Rk4Step(const Derivative& f, const State& x, const Input& u, double h) {
  const State k1 = f(x, u);
  const State k2 = f(State(x + (0.5 * h) * k1), u);
  const State k3 = f(State(x + (0.5 * h) * k2), u);
  const State k4 = f(State(x + h * k3), u);
  return State(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
}

// Integrates over `duration` in `substeps` equal RK4 steps (substeps >= 1, precondition), so a
// coarse sampling time does not cost accuracy.
template <typename State, typename Input, typename Derivative>
State Rk4Integrate(const Derivative& f, State x, const Input& u, double duration, int substeps) {
  assert(substeps >= 1);
  const double h = duration / substeps;
  for (int i = 0; i < substeps; ++i) x = Rk4Step(f, x, u, h);
  return x;
}

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_INTEGRATOR_H_
