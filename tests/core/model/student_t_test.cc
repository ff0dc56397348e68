#include "core/model/student_t.h"

#include <cmath>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

// Reference quantiles, each checked against Boost.Math evaluated in 50-digit arithmetic
// (cpp_bin_float_50) and, for dof = 4, against the closed-form CDF in 40-digit decimals.
struct Reference {
  double alpha;
  int dof;
  double t;
};
constexpr Reference kReferences[] = {
    {0.05, 1, 12.706204736174703939},  {0.05, 2, 4.3026527297494637234},
    {0.05, 5, 2.5705818356363154690},  {0.05, 10, 2.2281388519862747157},
    {0.05, 30, 2.0422724563012382836}, {0.05, 1000, 1.9623390808264084612},
    {0.01, 4, 4.6040948713499931977},
};

TEST(StudentTTest, MatchesHighPrecisionReferences) {
  for (const Reference& r : kReferences) {
    EXPECT_NEAR(StudentTQuantile(r.alpha, r.dof), r.t, 1e-10)
        << "alpha " << r.alpha << " dof " << r.dof;
  }
}

// dof 1 is the Cauchy distribution, dof 2 has a closed-form quantile too.
TEST(StudentTTest, MatchesClosedFormsForOneAndTwoDegreesOfFreedom) {
  for (double alpha : {0.5, 0.2, 0.1, 0.05, 0.01, 0.001}) {
    const double p = 1.0 - alpha / 2.0;
    EXPECT_NEAR(StudentTQuantile(alpha, 1), std::tan(M_PI * (p - 0.5)),
                1e-12 * std::tan(M_PI * (p - 0.5)))
        << alpha;
    EXPECT_NEAR(StudentTQuantile(alpha, 2), (2.0 * p - 1.0) / std::sqrt(2.0 * p * (1.0 - p)),
                1e-12 * StudentTQuantile(alpha, 2))
        << alpha;
  }
}

TEST(StudentTTest, TableEqualsPerCallQuantiles) {
  for (double confidence : {0.9, 0.95, 0.99}) {
    const StudentTTable table(confidence, 200);
    ASSERT_EQ(table.max_dof(), 200);
    for (int dof = 1; dof <= 200; ++dof) {
      EXPECT_EQ(table.Quantile(dof), StudentTQuantile(1.0 - confidence, dof)) << dof;
    }
  }
}

// For many degrees of freedom, the Cornish-Fisher expansion around the normal quantile z:
// t = z + (z^3 + z) / (4 dof) + (5 z^5 + 16 z^3 + 3 z) / (96 dof^2) + O(dof^-3).
TEST(StudentTTest, ApproachesTheNormalQuantile) {
  const StudentTTable table(0.95, 2000);
  for (int dof = 2; dof <= 2000; ++dof) EXPECT_LT(table.Quantile(dof), table.Quantile(dof - 1));
  const double z = 1.959963984540054;
  for (int dof : {500, 1000, 2000}) {
    const double n = dof;
    const double expansion = z + (z * z * z + z) / (4 * n) +
                             (5 * std::pow(z, 5) + 16 * z * z * z + 3 * z) / (96 * n * n);
    EXPECT_NEAR(table.Quantile(dof), expansion, 5.0 / (n * n * n)) << dof;
  }
}

}  // namespace
}  // namespace dynamem
