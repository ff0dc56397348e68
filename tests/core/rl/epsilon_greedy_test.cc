#include "core/rl/epsilon_greedy.h"

#include <cmath>
#include <random>
#include <vector>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(EpsilonScheduleTest, ThesisScheduleDecaysToItsFloor) {
  const EpsilonSchedule schedule;
  EXPECT_DOUBLE_EQ(schedule.At(0), 0.1);
  EXPECT_DOUBLE_EQ(schedule.At(1), 0.099);
  EXPECT_DOUBLE_EQ(schedule.At(100), 0.1 * std::pow(0.99, 100));  // 0.0366
  // 0.1 * 0.99^n falls below 0.001 after n = 459 trials.
  EXPECT_GT(schedule.At(458), 0.001);
  EXPECT_DOUBLE_EQ(schedule.At(459), 0.001);
  EXPECT_DOUBLE_EQ(schedule.At(999), 0.001);
}

TEST(EpsilonScheduleTest, Validates) {
  EpsilonSchedule schedule;
  schedule.decay = 0.0;
  EXPECT_NE(schedule.Validate().message().find("decay"), std::string::npos);
  schedule = {};
  schedule.minimum = 0.5;
  EXPECT_NE(schedule.Validate().message().find("minimum"), std::string::npos);
  schedule = {};
  schedule.initial = 1.5;
  EXPECT_NE(schedule.Validate().message().find("initial"), std::string::npos);
}

TEST(EpsilonGreedyTest, GreedyTakesTheFirstMaximum) {
  EXPECT_EQ(GreedyAction(std::vector<double>{1.0, 3.0, 3.0, 2.0}), 1);
  EXPECT_EQ(GreedyAction(std::vector<double>{-1.0}), 0);
  std::mt19937_64 rng(1);
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(EpsilonGreedyAction(std::vector<double>{0.0, 0.0, 1.0}, 0.0, rng), 2);
  }
}

TEST(EpsilonGreedyTest, ExploresAtTheNominalRate) {
  // P(greedy) = 1 - eps + eps / n = 0.8 for eps = 0.3, n = 3; each other action eps / n = 0.1.
  std::mt19937_64 rng(17);
  const std::vector<double> values = {0.0, 5.0, 1.0};
  const int kDraws = 100000;
  std::vector<int> counts(3, 0);
  for (int i = 0; i < kDraws; ++i) ++counts[EpsilonGreedyAction(values, 0.3, rng)];
  const double sigma = std::sqrt(0.8 * 0.2 / kDraws);  // 0.0013
  EXPECT_NEAR(counts[1] / static_cast<double>(kDraws), 0.8, 4.0 * sigma);
  EXPECT_NEAR(counts[0] / static_cast<double>(kDraws), 0.1, 4.0 * sigma);
  EXPECT_NEAR(counts[2] / static_cast<double>(kDraws), 0.1, 4.0 * sigma);
}

}  // namespace
}  // namespace dynamem
