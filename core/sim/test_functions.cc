#include "core/sim/test_functions.h"

#include <cmath>

namespace dynamem {

double ThesisTestFunction(double x) {
  const double phase = 2.0 * M_PI * x * x * x;
  const double s = std::sin(phase);
  return x - s * s * s * std::cos(phase) * std::exp(x * x * x * x);
}

}  // namespace dynamem
