#include "core/sim/random_input.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::Status RandomHeldInputOptions::Validate() const {
  if (limit.empty()) {
    return absl::InvalidArgumentError("RandomHeldInputOptions.limit must have >= 1 entry");
  }
  for (size_t i = 0; i < limit.size(); ++i) {
    if (!(std::isfinite(limit[i]) && limit[i] > 0.0)) {
      return absl::InvalidArgumentError(absl::StrCat("RandomHeldInputOptions.limit[", i,
                                                     "] must be finite and > 0, got ", limit[i]));
    }
  }
  if (min_hold < 1 || max_hold < min_hold) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RandomHeldInputOptions needs 1 <= min_hold <= max_hold, got min_hold = ", min_hold,
        ", max_hold = ", max_hold));
  }
  return absl::OkStatus();
}

absl::StatusOr<RandomHeldInput> RandomHeldInput::Create(const RandomHeldInputOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return RandomHeldInput(options);
}

RandomHeldInput::RandomHeldInput(const RandomHeldInputOptions& options)
    : options_(options), value_(options.limit.size(), 0.0) {}

const std::vector<double>& RandomHeldInput::Next(std::mt19937_64& rng) {
  if (steps_left_ == 0) {
    for (size_t i = 0; i < value_.size(); ++i) {
      value_[i] =
          std::uniform_real_distribution<double>(-options_.limit[i], options_.limit[i])(rng);
    }
    steps_left_ = std::uniform_int_distribution<int>(options_.min_hold, options_.max_hold)(rng);
  }
  --steps_left_;
  return value_;
}

}  // namespace dynamem
