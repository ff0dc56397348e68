// Closed-form test functions of the thesis, used to exercise the LLR model where the true output
// is known. Pure functions, thread-safe.
#ifndef DYNAMEM_CORE_SIM_TEST_FUNCTIONS_H_
#define DYNAMEM_CORE_SIM_TEST_FUNCTIONS_H_

namespace dynamem {

// The 1-D nonlinear test function of thesis Eq. (3-3), on the domain [0, 1]:
//   y = x - sin^3(2 pi x^3) cos(2 pi x^3) exp(x^4).
// Slow for small x and increasingly fast towards x = 1, so one fixed K cannot suit all of it.
double ThesisTestFunction(double x);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_SIM_TEST_FUNCTIONS_H_
