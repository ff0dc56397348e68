#include "core/sim/random_input.h"

#include <cmath>
#include <random>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(RandomHeldInputTest, StaysWithinLimitsAndHoldsWithinRange) {
  RandomHeldInputOptions options;
  options.limit = {1.5, 1.0};
  options.min_hold = 2;
  options.max_hold = 4;
  absl::StatusOr<RandomHeldInput> input = RandomHeldInput::Create(options);
  ASSERT_TRUE(input.ok()) << input.status();
  std::mt19937_64 rng(3);
  std::vector<double> previous;
  int run = 0, runs = 0;
  double sum_sq0 = 0.0;
  const int kSteps = 20000;
  for (int t = 0; t < kSteps; ++t) {
    const std::vector<double> u = input->Next(rng);
    EXPECT_LE(std::fabs(u[0]), 1.5);
    EXPECT_LE(std::fabs(u[1]), 1.0);
    sum_sq0 += u[0] * u[0];
    if (u == previous) {
      ++run;
    } else {
      if (t > 0) {
        EXPECT_GE(run, 2);
        EXPECT_LE(run, 4);
        ++runs;
      }
      run = 1;
    }
    previous = u;
  }
  // Mean hold 3 steps; uniform on [-1.5, 1.5] has variance 1.5^2 / 3 = 0.75.
  EXPECT_NEAR(static_cast<double>(kSteps) / runs, 3.0, 0.1);
  EXPECT_NEAR(sum_sq0 / kSteps, 0.75, 0.05);
}

TEST(RandomHeldInputTest, SameSeedSameSignal) {
  RandomHeldInputOptions options;
  options.limit = {1.0};
  RandomHeldInput a = *RandomHeldInput::Create(options), b = *RandomHeldInput::Create(options);
  std::mt19937_64 rng_a(11), rng_b(11);
  for (int t = 0; t < 100; ++t) EXPECT_EQ(a.Next(rng_a), b.Next(rng_b));
}

TEST(RandomHeldInputTest, RejectsBadOptions) {
  RandomHeldInputOptions options;
  EXPECT_FALSE(RandomHeldInput::Create(options).ok());
  options.limit = {1.0, 0.0};
  EXPECT_EQ(RandomHeldInput::Create(options).status().message(),
            "RandomHeldInputOptions.limit[1] must be finite and > 0, got 0");
  options.limit = {1.0};
  options.min_hold = 3;
  options.max_hold = 2;
  EXPECT_FALSE(RandomHeldInput::Create(options).ok());
}

}  // namespace
}  // namespace dynamem
