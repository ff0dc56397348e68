// Epsilon-greedy action selection and the thesis' exploration schedule (Section 4-2-2),
// epsilon(n_t) = max(initial * decay^n_t, minimum) for trial n_t = 0, 1, .... Pure functions; the
// random generator is the caller's (seeded there), so the functions are thread-safe per generator.
#ifndef DYNAMEM_CORE_RL_EPSILON_GREEDY_H_
#define DYNAMEM_CORE_RL_EPSILON_GREEDY_H_

#include <cstdint>
#include <random>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace dynamem {

struct EpsilonSchedule {
  // Exploration rate of the first trial (n_t = 0). Default 0.1 (thesis). In [0, 1].
  double initial = 0.1;
  // Factor per trial. Default 0.99 (thesis); 1 keeps epsilon constant. In (0, 1].
  double decay = 0.99;
  // Floor: the thesis keeps 0.001 because decaying to zero occasionally locked in a sub-optimal
  // policy. In [0, initial].
  double minimum = 0.001;

  // The exploration rate of trial `trial` (0-based, >= 0): any trial count, so that a long-lived
  // agent's count is never truncated (a negative exponent would give epsilon > 1).
  double At(int64_t trial) const;
  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

// The action of largest value; ties go to the smallest index, so a policy is a deterministic
// function of the values.
int GreedyAction(absl::Span<const double> values);

// With probability epsilon an action drawn uniformly from all of them (the greedy one included),
// otherwise GreedyAction(values). Draws one or two numbers from `rng`.
int EpsilonGreedyAction(absl::Span<const double> values, double epsilon, std::mt19937_64& rng);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_EPSILON_GREEDY_H_
