#include <cstdint>

#include "absl/time/time.h"
#include "gtest/gtest.h"
#include "server/ops/log.h"

namespace dynamem::ops {
namespace {

class LogLimiterTest : public ::testing::Test {
 protected:
  absl::Time now_ = absl::FromUnixSeconds(1000);
  LogLimiter limiter_{{.interval = absl::Seconds(10), .burst = 3}, [this] { return now_; }};
};

TEST_F(LogLimiterTest, LetsABurstThroughThenDropsUntilTheWindowEnds) {
  int64_t dropped = -1;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(limiter_.Allow("Predict 3", &dropped));
    EXPECT_EQ(dropped, 0);
  }
  for (int i = 0; i < 5; ++i) EXPECT_FALSE(limiter_.Allow("Predict 3", &dropped));
  now_ += absl::Seconds(9);
  EXPECT_FALSE(limiter_.Allow("Predict 3", &dropped));
  now_ += absl::Seconds(1);
  ASSERT_TRUE(limiter_.Allow("Predict 3", &dropped));
  EXPECT_EQ(dropped, 6);  // the count goes with the first line of the new window, once
  ASSERT_TRUE(limiter_.Allow("Predict 3", &dropped));
  EXPECT_EQ(dropped, 0);
}

TEST_F(LogLimiterTest, KeysHaveWindowsOfTheirOwn) {
  int64_t dropped = 0;
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(limiter_.Allow("Predict 3", &dropped));
  EXPECT_FALSE(limiter_.Allow("Predict 3", &dropped));
  EXPECT_TRUE(limiter_.Allow("GetSession 5", &dropped));
  EXPECT_EQ(dropped, 0);
}

TEST_F(LogLimiterTest, AQuietKeyStartsAFreshWindow) {
  int64_t dropped = 0;
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(limiter_.Allow("Control 9", &dropped));
  now_ += absl::Minutes(5);
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(limiter_.Allow("Control 9", &dropped));
    EXPECT_EQ(dropped, 0);
  }
}

}  // namespace
}  // namespace dynamem::ops
