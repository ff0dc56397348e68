// Distance measures over input vectors: the 1-norm (the thesis' default), the 2-norm and the
// max-norm, with per-dimension scale factors and periodic (wrapped-angle) dimensions.
// Plain value types; all functions are pure and thread-safe.
#ifndef DYNAMEM_CORE_MEMORY_METRIC_H_
#define DYNAMEM_CORE_MEMORY_METRIC_H_

#include <cmath>
#include <vector>

#include "absl/status/status.h"

namespace dynamem {

enum class Norm {
  kL1,    // sum_i s_i |a_i - b_i|
  kL2,    // sqrt(sum_i (s_i (a_i - b_i))^2)
  kLinf,  // max_i s_i |a_i - b_i|
};

// How distances between input vectors are measured. Validate() once before use.
struct MetricOptions {
  // Default: the 1-norm, as in Section 3-3-1 of the thesis.
  Norm norm = Norm::kL1;
  // Per-dimension scale factors s_i > 0 (finite). Empty means 1 for every dimension; otherwise
  // one entry per input dimension.
  std::vector<double> scales;
  // Per-dimension period P_i: 0 means not periodic; P_i > 0 makes dimension i wrap, so that
  // values a and a + P_i are the same point and distances go the shorter way round. Empty means
  // no periodic dimension; otherwise one entry per input dimension.
  std::vector<double> periods;

  // Checks the fields against an input dimension `dim`; the message names the field.
  absl::Status Validate(int dim) const;
};

// The per-dimension absolute difference, the shorter way round when `period` > 0; finite for
// any finite a and b.
inline double AxisDistance(double a, double b, double period) {
  double d = std::fabs(a - b);
  if (period > 0.0) {
    if (d >= period) {
      // a - b may have overflowed (a = 1e308, b = -1e308), and fmod(inf, p) would be NaN: then
      // reduce each first (fmod is exact). Off the common path, where d < period.
      if (!std::isfinite(d)) d = std::fabs(std::fmod(a, period) - std::fmod(b, period));
      d = std::fmod(d, period);
    }
    if (d > 0.5 * period) d = period - d;
  }
  return d;
}

// Names a norm for messages and CSV headers: "l1", "l2", "linf".
const char* NormName(Norm norm);
// Parses "l1" | "l2" | "linf".
bool ParseNorm(const char* text, Norm* norm);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MEMORY_METRIC_H_
