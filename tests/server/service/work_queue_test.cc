// The service's WorkQueue: closures run in the order posted, on its threads, and past
// max_queued waiting closures Post runs the next one on the caller's thread instead of queueing it.
#include "server/service/work_queue.h"

#include <atomic>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "gtest/gtest.h"

namespace dynamem::server {
namespace {

TEST(LearnerTest, PastItsQueueTheCallerRunsTheWork) {
  absl::Notification started, release;
  absl::Mutex mu;
  std::vector<int> order;
  std::vector<std::thread::id> threads;
  const auto note = [&](int i) {
    absl::MutexLock lock(&mu);
    order.push_back(i);
    threads.push_back(std::this_thread::get_id());
  };
  {
    WorkQueue queue(/*threads=*/1, /*max_queued=*/2);
    queue.Post([&] {
      started.Notify();
      release.WaitForNotification();
      note(0);
    });
    started.WaitForNotification();  // the thread holds the first; the queue is empty
    queue.Post([&] { note(1); });
    queue.Post([&] { note(2); });
    queue.Post([&] { note(3); });  // the queue is full: runs here, now
    {
      absl::MutexLock lock(&mu);
      ASSERT_EQ(order, std::vector<int>({3}));
      EXPECT_EQ(threads[0], std::this_thread::get_id());
    }
    release.Notify();
  }  // the destructor runs what was queued
  absl::MutexLock lock(&mu);
  EXPECT_EQ(order, std::vector<int>({3, 0, 1, 2}));
  for (size_t i = 1; i < threads.size(); ++i) EXPECT_NE(threads[i], std::this_thread::get_id());
}

}  // namespace
}  // namespace dynamem::server
