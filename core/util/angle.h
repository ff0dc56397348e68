// Angles wrapped to [-pi, pi), shared by the simulators and the tasks. Pure, thread-safe.
#ifndef DYNAMEM_CORE_UTIL_ANGLE_H_
#define DYNAMEM_CORE_UTIL_ANGLE_H_

#include <cmath>

namespace dynamem {

// theta wrapped to [-pi, pi). An angle already in range is returned as is: the fmod could move it
// by an ulp, enough to carry an angle of exactly 10 degrees across a strict goal boundary.
inline double WrapAngle(double theta) {
  if (theta >= -M_PI && theta < M_PI) return theta;
  double wrapped = std::fmod(theta + M_PI, 2.0 * M_PI);
  if (wrapped < 0.0) wrapped += 2.0 * M_PI;
  // Adding 2 pi to a tiny negative remainder rounds to exactly 2 pi, i.e. +pi after the shift.
  wrapped -= M_PI;
  return wrapped >= M_PI ? -M_PI : wrapped;
}

}  // namespace dynamem

#endif  // DYNAMEM_CORE_UTIL_ANGLE_H_
