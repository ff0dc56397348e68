#include "core/model/student_t.h"

#include <boost/math/distributions/students_t.hpp>

namespace dynamem {

double StudentTQuantile(double alpha, int dof) {
  assert(alpha > 0.0 && alpha < 1.0 && dof >= 1);
  const boost::math::students_t_distribution<double> t(dof);
  // The complement form keeps full relative precision for small alpha.
  return boost::math::quantile(boost::math::complement(t, 0.5 * alpha));
}

StudentTTable::StudentTTable(double confidence, int max_dof) {
  assert(max_dof >= 1);
  quantiles_.reserve(max_dof);
  for (int dof = 1; dof <= max_dof; ++dof) {
    quantiles_.push_back(StudentTQuantile(1.0 - confidence, dof));
  }
}

}  // namespace dynamem
