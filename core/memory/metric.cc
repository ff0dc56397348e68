#include "core/memory/metric.h"

#include <cstring>

#include "absl/strings/str_cat.h"

namespace dynamem {

absl::Status MetricOptions::Validate(int dim) const {
  if (!scales.empty()) {
    if (static_cast<int>(scales.size()) != dim) {
      return absl::InvalidArgumentError(
          absl::StrCat("metric.scales: has ", scales.size(), " entries, expected 0 or ", dim));
    }
    for (int i = 0; i < dim; ++i) {
      if (!(scales[i] > 0.0) || !std::isfinite(scales[i])) {
        return absl::InvalidArgumentError(
            absl::StrCat("metric.scales[", i, "]: must be finite and > 0, got ", scales[i]));
      }
    }
  }
  if (!periods.empty()) {
    if (static_cast<int>(periods.size()) != dim) {
      return absl::InvalidArgumentError(
          absl::StrCat("metric.periods: has ", periods.size(), " entries, expected 0 or ", dim));
    }
    for (int i = 0; i < dim; ++i) {
      if (!(periods[i] >= 0.0) || !std::isfinite(periods[i])) {
        return absl::InvalidArgumentError(
            absl::StrCat("metric.periods[", i,
                         "]: must be finite and >= 0 (0 = not periodic), got ", periods[i]));
      }
    }
  }
  return absl::OkStatus();
}

const char* NormName(Norm norm) {
  switch (norm) {
    case Norm::kL1:
      return "l1";
    case Norm::kL2:
      return "l2";
    case Norm::kLinf:
      return "linf";
  }
  return "?";
}

bool ParseNorm(const char* text, Norm* norm) {
  for (Norm n : {Norm::kL1, Norm::kL2, Norm::kLinf}) {
    if (std::strcmp(text, NormName(n)) == 0) {
      *norm = n;
      return true;
    }
  }
  return false;
}

}  // namespace dynamem
