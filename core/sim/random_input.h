// RandomHeldInput: a piecewise-constant random excitation signal for identification runs. Each
// input component is drawn uniformly within its limit and held for a random number of sampling
// steps, so the system sees both steps and sustained pushes (a fresh value every step would
// average out to almost nothing on a slow mechanical system). The generator is injected and
// seeded by the caller; the object is a small value, not thread-safe (Next mutates it).
#ifndef DYNAMEM_CORE_SIM_RANDOM_INPUT_H_
#define DYNAMEM_CORE_SIM_RANDOM_INPUT_H_

#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dynamem {

struct RandomHeldInputOptions {
  // Per component: values are uniform in [-limit[i], limit[i]]. Required, every entry > 0.
  std::vector<double> limit;
  // A drawn value is held for a uniform number of steps in [min_hold, max_hold]. Defaults 1 and 5
  // (0.05 s to 0.25 s at the two-link arm's Ts). 1 <= min_hold <= max_hold.
  int min_hold = 1;
  int max_hold = 5;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

class RandomHeldInput {
 public:
  static absl::StatusOr<RandomHeldInput> Create(const RandomHeldInputOptions& options);

  // The input for the next sampling step; draws from `rng` when the held value expires.
  const std::vector<double>& Next(std::mt19937_64& rng);

 private:
  explicit RandomHeldInput(const RandomHeldInputOptions& options);

  RandomHeldInputOptions options_;
  std::vector<double> value_;
  int steps_left_ = 0;
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_RANDOM_INPUT_H_
