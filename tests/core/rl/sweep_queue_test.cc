#include "core/rl/sweep_queue.h"

#include <cmath>
#include <limits>
#include <string>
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

TEST(SweepQueueTest, RestoredQueuePopsAndDropsExactlyAsTheSavedOne) {
  SweepQueue queue(4);
  const double a[] = {0.25, -1.5};
  const double b[] = {-3.0, 4.5};
  queue.Push(a, 0, 0.3);
  queue.Push(b, 1, 2.0);
  queue.Push(a, 2, 0.3);  // ties with action 0: pops after it
  queue.Push(b, 0, 0.1);
  queue.Push(a, 1, 0.05);  // dropped
  SweepEntry entry;
  ASSERT_TRUE(queue.Pop(&entry));
  std::string bytes;
  CheckpointWriter writer(&bytes);
  queue.Save(writer);
  CheckpointReader reader(bytes);
  absl::StatusOr<SweepQueue> restored = SweepQueue::Restore(reader, 4, 2, 3);
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ(reader.remaining(), 0u);
  EXPECT_EQ(restored->size(), queue.size());
  EXPECT_EQ(restored->dropped(), 1);
  // The same pushes afterwards: the same pairs leave in the same order, ties included.
  for (SweepQueue* q : {&queue, &*restored}) {
    q->Push(b, 2, 0.3);
    q->Push(a, 1, 0.2);
  }
  SweepEntry x, y;
  while (queue.Pop(&x)) {
    ASSERT_TRUE(restored->Pop(&y));
    EXPECT_EQ(y.action, x.action);
    EXPECT_EQ(y.priority, x.priority);
    EXPECT_EQ(y.state, x.state);
  }
  EXPECT_TRUE(restored->empty());
  EXPECT_EQ(restored->dropped(), queue.dropped());
}

TEST(SweepQueueTest, RestoreRejectsQueuesThatDoNotFit) {
  SweepQueue queue(4);
  const double s[] = {1.0, 2.0};
  queue.Push(s, 2, 0.5);
  queue.Push(s, 1, 0.7);
  std::string bytes;
  CheckpointWriter writer(&bytes);
  queue.Save(writer);
  const auto restore = [&bytes](size_t capacity, int state_dim, int num_actions) {
    CheckpointReader reader(bytes);
    return SweepQueue::Restore(reader, capacity, state_dim, num_actions).status();
  };
  EXPECT_TRUE(restore(2, 2, 3).ok());
  EXPECT_EQ(restore(1, 2, 3).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(restore(4, 3, 3).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(restore(4, 2, 2).code(), absl::StatusCode::kInvalidArgument);
  for (size_t n = 0; n < bytes.size(); ++n) {
    CheckpointReader reader(absl::string_view(bytes).substr(0, n));
    EXPECT_EQ(SweepQueue::Restore(reader, 4, 2, 3).status().code(), absl::StatusCode::kDataLoss)
        << n;
  }
  // A priority that is not a number.
  std::string nan_priority = bytes;
  std::string nan_bits;
  CheckpointWriter(&nan_bits).PutDouble(NAN);
  nan_priority.replace(8 + 8 + 8 + 8, 8, nan_bits);  // next_sequence, dropped, size, sequence
  CheckpointReader reader(nan_priority);
  EXPECT_EQ(SweepQueue::Restore(reader, 4, 2, 3).status().code(), absl::StatusCode::kDataLoss);
  // Counters so large that the next Push would wrap the push order or overflow the drop count.
  for (size_t at : {size_t{0}, size_t{8}}) {
    std::string huge = bytes;
    std::string max_bits;
    CheckpointWriter(&max_bits).PutU64(at == 0 ? std::numeric_limits<uint64_t>::max()
                                               : uint64_t{std::numeric_limits<int64_t>::max()});
    huge.replace(at, 8, max_bits);
    CheckpointReader huge_reader(huge);
    const absl::Status restored = SweepQueue::Restore(huge_reader, 4, 2, 3).status();
    EXPECT_EQ(restored.code(), absl::StatusCode::kDataLoss) << at;
    EXPECT_NE(restored.message().find(at == 0 ? "next_sequence" : "dropped"), std::string::npos)
        << restored;
  }
}

}  // namespace
}  // namespace dynamem
