// The metric against closed forms: each norm with scales and periods (Distance), the axis distance
// round a period, validation naming the field, and the norms' names.
#include "core/memory/metric.h"

#include <cmath>
#include <limits>
#include <vector>

#include "core/memory/brute_force.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(AxisDistanceTest, GoesTheShorterWayRoundAPeriod) {
  EXPECT_DOUBLE_EQ(AxisDistance(1.0, 4.0, 0.0), 3.0);
  EXPECT_DOUBLE_EQ(AxisDistance(0.1, 6.1, 2 * M_PI), 2 * M_PI - 6.0);
  EXPECT_DOUBLE_EQ(AxisDistance(-3.0, 3.0, 2 * M_PI), 2 * M_PI - 6.0);
  // Whole periods apart is the same point; half a period is as far as it gets.
  EXPECT_NEAR(AxisDistance(0.5, 0.5 + 3 * 2.0, 2.0), 0.0, 1e-15);
  EXPECT_DOUBLE_EQ(AxisDistance(0.0, 1.0, 2.0), 1.0);
  EXPECT_DOUBLE_EQ(AxisDistance(0.0, 7.0, 2.0), 1.0);
}

TEST(AxisDistanceTest, StaysFiniteWhereTheDifferenceOverflows) {
  const double big = std::numeric_limits<double>::max();
  const double d = AxisDistance(big, -big, 2.0);
  EXPECT_TRUE(std::isfinite(d));
  EXPECT_GE(d, 0.0);
  EXPECT_LE(d, 1.0);
}

TEST(DistanceTest, EachNormWithScalesMatchesItsClosedForm) {
  const double a[3] = {1.0, -2.0, 0.5};
  const double b[3] = {4.0, 2.0, 0.5};
  MetricOptions metric;
  metric.scales = {2.0, 0.5, 3.0};
  // Scaled axis distances: 6, 2, 0.
  metric.norm = Norm::kL1;
  EXPECT_DOUBLE_EQ(Distance(metric, a, b, 3), 8.0);
  metric.norm = Norm::kL2;
  EXPECT_DOUBLE_EQ(Distance(metric, a, b, 3), std::sqrt(40.0));
  metric.norm = Norm::kLinf;
  EXPECT_DOUBLE_EQ(Distance(metric, a, b, 3), 6.0);
}

TEST(DistanceTest, PeriodicDimensionsWrapBeforeTheyAreScaled) {
  const double a[2] = {0.1, 0.0};
  const double b[2] = {6.2, 1.0};
  MetricOptions metric;
  metric.periods = {2 * M_PI, 0.0};
  metric.scales = {10.0, 1.0};
  EXPECT_NEAR(Distance(metric, a, b, 2), 10.0 * (2 * M_PI - 6.1) + 1.0, 1e-12);
}

TEST(MetricOptionsTest, ValidationNamesTheField) {
  MetricOptions metric;
  EXPECT_TRUE(metric.Validate(3).ok());
  metric.scales = {1.0, 2.0};
  EXPECT_EQ(metric.Validate(3).message(), "metric.scales: has 2 entries, expected 0 or 3");
  metric.scales = {1.0, 0.0, 1.0};
  EXPECT_EQ(metric.Validate(3).message(), "metric.scales[1]: must be finite and > 0, got 0");
  metric.scales = {1.0, 1.0, std::numeric_limits<double>::infinity()};
  EXPECT_EQ(metric.Validate(3).message(), "metric.scales[2]: must be finite and > 0, got inf");
  metric.scales = {};
  metric.periods = {0.0, -1.0, 0.0};
  EXPECT_EQ(metric.Validate(3).message(),
            "metric.periods[1]: must be finite and >= 0 (0 = not periodic), got -1");
  metric.periods = {0.0, std::nan(""), 0.0};
  EXPECT_FALSE(metric.Validate(3).ok());
  metric.periods = {0.0};
  EXPECT_EQ(metric.Validate(3).message(), "metric.periods: has 1 entries, expected 0 or 3");
}

TEST(NormNameTest, NamesParseBack) {
  for (Norm norm : {Norm::kL1, Norm::kL2, Norm::kLinf}) {
    Norm parsed = Norm::kL1;
    ASSERT_TRUE(ParseNorm(NormName(norm), &parsed)) << NormName(norm);
    EXPECT_EQ(parsed, norm);
  }
  Norm untouched = Norm::kL2;
  EXPECT_FALSE(ParseNorm("L1", &untouched));
  EXPECT_FALSE(ParseNorm("", &untouched));
  EXPECT_EQ(untouched, Norm::kL2);
}

}  // namespace
}  // namespace dynamem
