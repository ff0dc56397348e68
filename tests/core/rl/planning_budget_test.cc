#include "core/rl/planning_budget.h"

#include <chrono>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

TEST(PlanningBudgetTest, CountBudgetGrantsExactlyN) {
  PlanningBudgetOptions options;  // N_m = 3
  PlanningBudget budget(options);
  int granted = 0;
  while (budget.Next()) ++granted;
  EXPECT_EQ(granted, 3);
  EXPECT_EQ(budget.used(), 3);
  EXPECT_FALSE(budget.Next());
  options.max_transitions = 0;
  EXPECT_FALSE(PlanningBudget(options).Next());
}

TEST(PlanningBudgetTest, TimeBudgetStopsAtTheDeadline) {
  PlanningBudgetOptions options;
  options.max_transitions = -1;
  options.max_seconds = 2e-3;
  const auto start = std::chrono::steady_clock::now();
  PlanningBudget budget(options);
  while (budget.Next()) {
  }
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_GE(elapsed, 2e-3);
  EXPECT_LT(elapsed, 0.5);  // stopped, even on a loaded machine
  EXPECT_GT(budget.used(), 100);
  // Both limits: the count runs out first.
  options.max_transitions = 5;
  options.max_seconds = 10.0;
  PlanningBudget both(options);
  while (both.Next()) {
  }
  EXPECT_EQ(both.used(), 5);
}

// A finite limit too long for the clock (1e12 s does not fit its nanoseconds) is no time limit
// in practice: planning is not cut short by an overflowed deadline.
TEST(PlanningBudgetTest, HugeTimeLimitDoesNotStopPlanning) {
  for (double seconds : {1e12, 1e300, 9.3e9, 2e9}) {
    SCOPED_TRACE(seconds);
    PlanningBudgetOptions options;
    options.max_transitions = 5;
    options.max_seconds = seconds;
    ASSERT_TRUE(options.Validate().ok());
    PlanningBudget counted(options);
    while (counted.Next()) {
    }
    EXPECT_EQ(counted.used(), 5);
    options.max_transitions = -1;
    ASSERT_TRUE(options.Validate().ok());
    PlanningBudget timed(options);
    for (int i = 0; i < 1000; ++i) ASSERT_TRUE(timed.Next()) << i;
  }
}

TEST(PlanningBudgetTest, Validates) {
  PlanningBudgetOptions options;
  options.max_transitions = -1;  // and no time limit: would never end
  EXPECT_NE(options.Validate().message().find("max_seconds"), std::string::npos);
  options.max_seconds = 0.0;
  EXPECT_NE(options.Validate().message().find("max_seconds"), std::string::npos);
  options = {};
  options.max_transitions = -3;
  EXPECT_NE(options.Validate().message().find("max_transitions"), std::string::npos);
}

}  // namespace
}  // namespace dynamem
