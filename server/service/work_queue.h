// LearningQueue: a bounded work queue and the threads on which the service runs the learning of
// answered Control steps, off gRPC's callback threads. gRPC runs a reaction on the thread that
// completed the operation, and in-process that thread also moves other calls' bytes; a reaction
// that learns for tens of microseconds there delays the answer it has just written (measured in
// bench/service_bench: 1.5x the echo's latency with the learning inline, 1.2x with it here, for a
// client that waits between steps as a robot does). The gRPC performance guide says the same: do
// not block in reactions.
//
// A fixed number of threads take posted closures in order; the closures of one session are
// serialised by the session itself. The queue is bounded: past max_queued closures, Post runs
// the closure on the caller's thread (the caller-runs policy), which slows the poster instead of
// growing the queue. Owns its threads: the destructor runs what was posted, then
// joins them. Thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_LEARNING_QUEUE_H_
#define DYNAMEM_SERVER_SERVICE_LEARNING_QUEUE_H_

#include <cstddef>
#include <deque>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/any_invocable.h"
#include "absl/synchronization/mutex.h"

namespace dynamem::server {

class LearningQueue {
 public:
  // `threads` >= 1, `max_queued` >= 1.
  explicit LearningQueue(int threads, size_t max_queued = 4096);
  LearningQueue(const LearningQueue&) = delete;
  LearningQueue& operator=(const LearningQueue&) = delete;
  ~LearningQueue();

  void Post(absl::AnyInvocable<void() &&> work);

 private:
  void Run();

  const size_t max_queued_;
  absl::Mutex mu_;
  std::deque<absl::AnyInvocable<void() &&>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_LEARNING_QUEUE_H_
