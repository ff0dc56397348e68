#include "core/rl/sweep_queue.h"

#include <vector>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

std::vector<int> PopActions(SweepQueue& queue) {
  std::vector<int> actions;
  SweepEntry entry;
  while (queue.Pop(&entry)) actions.push_back(entry.action);
  return actions;
}

TEST(SweepQueueTest, PopsHighestFirstAndTiesInPushOrder) {
  SweepQueue queue(10);
  const double s[] = {0.5, -1.0};
  queue.Push(s, 0, 0.3);
  queue.Push(s, 1, 2.0);
  queue.Push(s, 2, 0.3);
  queue.Push(s, 3, 1.0);
  queue.Push(s, 4, 0.3);
  EXPECT_EQ(queue.size(), 5u);
  EXPECT_EQ(PopActions(queue), (std::vector<int>{1, 3, 0, 2, 4}));
  EXPECT_TRUE(queue.empty());
}

TEST(SweepQueueTest, KeepsTheStateOfEachPair) {
  SweepQueue queue(4);
  const double a[] = {1.0, 2.0};
  const double b[] = {-3.0, 4.5};
  queue.Push(a, 2, 0.1);
  queue.Push(b, 1, 0.2);
  SweepEntry entry;
  ASSERT_TRUE(queue.Pop(&entry));
  EXPECT_EQ(entry.action, 1);
  EXPECT_EQ(entry.priority, 0.2);
  EXPECT_EQ(std::vector<double>(entry.state.begin(), entry.state.end()),
            (std::vector<double>{-3.0, 4.5}));
  ASSERT_TRUE(queue.Pop(&entry));
  EXPECT_EQ(std::vector<double>(entry.state.begin(), entry.state.end()),
            (std::vector<double>{1.0, 2.0}));
  EXPECT_FALSE(queue.Pop(&entry));
}

TEST(SweepQueueTest, BoundDropsTheLowestNewestFirst) {
  SweepQueue queue(3);
  const double s[] = {0.0};
  queue.Push(s, 0, 1.0);
  queue.Push(s, 1, 0.5);
  queue.Push(s, 2, 3.0);
  EXPECT_EQ(queue.dropped(), 0);
  queue.Push(s, 3, 2.0);  // drops action 1 (0.5)
  EXPECT_EQ(queue.size(), 3u);
  queue.Push(s, 4, 0.1);  // the new pair is the lowest: dropped at once
  queue.Push(s, 5, 1.0);  // ties with action 0 at the bottom: the newer (5) goes
  EXPECT_EQ(queue.size(), 3u);
  EXPECT_EQ(queue.dropped(), 3);
  EXPECT_EQ(PopActions(queue), (std::vector<int>{2, 3, 0}));
}

}  // namespace
}  // namespace dynamem
