// Two-sided Student t quantiles t_{alpha/2, dof} for prediction intervals (thesis Appendix A-2),
// from Boost.Math, and a table of them indexed by degrees of freedom. A table is filled once in
// its constructor and read-only afterwards, so concurrent lookups are safe; it owns its values.
#ifndef DYNAMEM_CORE_MODEL_STUDENT_T_H_
#define DYNAMEM_CORE_MODEL_STUDENT_T_H_

#include <cassert>
#include <vector>

namespace dynamem {

// The upper alpha/2 quantile of Student's t distribution with `dof` degrees of freedom, i.e. the
// t with P(|T| <= t) = 1 - alpha. Preconditions: 0 < alpha < 1, dof >= 1. Costs a few
// microseconds (Boost's quantile iterates), so hot paths use StudentTTable.
double StudentTQuantile(double alpha, int dof);

class StudentTTable {
 public:
  // Holds t_{alpha/2, dof} for dof in [1, max_dof], alpha = 1 - confidence.
  // Preconditions: 0 < confidence < 1, max_dof >= 1.
  StudentTTable(double confidence, int max_dof);

  int max_dof() const { return static_cast<int>(quantiles_.size()); }
  // Precondition: 1 <= dof <= max_dof().
  double Quantile(int dof) const {
    assert(dof >= 1 && dof <= max_dof());
    return quantiles_[dof - 1];
  }

 private:
  std::vector<double> quantiles_;  // quantiles_[dof - 1]
};

}  // namespace dynamem

#endif  // DYNAMEM_CORE_MODEL_STUDENT_T_H_
