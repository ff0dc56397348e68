#include "core/rl/epsilon_greedy.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace dynamem {

double EpsilonSchedule::At(int64_t trial) const {
  assert(trial >= 0);
  return std::max(initial * std::pow(decay, static_cast<double>(trial)), minimum);
}

absl::Status EpsilonSchedule::Validate() const {
  if (!(initial >= 0.0 && initial <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("EpsilonSchedule.initial must be in [0, 1], got ", initial));
  }
  if (!(decay > 0.0 && decay <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("EpsilonSchedule.decay must be in (0, 1], got ", decay));
  }
  if (!(minimum >= 0.0 && minimum <= initial)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "EpsilonSchedule.minimum must be in [0, initial = ", initial, "], got ", minimum));
  }
  return absl::OkStatus();
}

int GreedyAction(absl::Span<const double> values) {
  assert(!values.empty());
  int best = 0;
  for (int a = 1; a < static_cast<int>(values.size()); ++a) {
    if (values[a] > values[best]) best = a;
  }
  return best;
}

int EpsilonGreedyAction(absl::Span<const double> values, double epsilon, std::mt19937_64& rng) {
  assert(!values.empty());
  if (epsilon > 0.0 && std::uniform_real_distribution<double>(0.0, 1.0)(rng) < epsilon) {
    return std::uniform_int_distribution<int>(0, static_cast<int>(values.size()) - 1)(rng);
  }
  return GreedyAction(values);
}

}  // namespace dynamem
