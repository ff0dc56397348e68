#include "core/util/validate.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::Status CheckFiniteVector(absl::Span<const double> values, int dim, absl::string_view field) {
  if (static_cast<int>(values.size()) != dim) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": has ", values.size(), " values, expected ", dim));
  }
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "]: must be finite, got ", values[i]));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckPositive(absl::string_view field, double value) {
  if (std::isfinite(value) && value > 0.0) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(field, " must be finite and > 0, got ", value));
}

absl::Status CheckNonNegative(absl::string_view field, double value) {
  if (std::isfinite(value) && value >= 0.0) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(field, " must be finite and >= 0, got ", value));
}

}  // namespace dynamem
