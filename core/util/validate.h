// Argument checks shared by the public entry points of core/: each returns INVALID_ARGUMENT with a
// message that names the field. Pure functions, thread-safe.
#ifndef DYNAMEM_CORE_UTIL_VALIDATE_H_
#define DYNAMEM_CORE_UTIL_VALIDATE_H_

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace dynamem {

// OK when `values` has exactly `dim` entries, all finite; otherwise names `field` (and the index of
// the first non-finite entry) in the message.
absl::Status CheckFiniteVector(absl::Span<const double> values, int dim, absl::string_view field);

// OK when `value` is finite and > 0 (CheckPositive) or >= 0 (CheckNonNegative); the message reads
// "<field> must be finite and > 0, got <value>".
absl::Status CheckPositive(absl::string_view field, double value);
absl::Status CheckNonNegative(absl::string_view field, double value);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_UTIL_VALIDATE_H_
