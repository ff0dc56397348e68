// WorkQueue: a bounded work queue and its threads, on which the service runs work off gRPC's
// callback threads: the learning of answered Control steps, and the unary calls that wait on
// the store or compute for long. gRPC runs a reaction on the thread that completed the
// operation, and that thread also moves other calls' bytes: work done there delays the answers
// of every stream it serves meanwhile. The gRPC performance guide says the same: do not block
// in reactions.
//
// A fixed number of threads take posted closures in order (the closures of one session are
// serialised by the session itself). The queue is bounded: past max_queued closures, Post runs
// the closure on the caller's thread (the caller-runs policy), which slows the poster instead of
// growing the queue. Owns its threads: the destructor runs what was posted, then joins them.
// Thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_WORK_QUEUE_H_
#define DYNAMEM_SERVER_SERVICE_WORK_QUEUE_H_

#include <cstddef>
#include <deque>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/any_invocable.h"
#include "absl/synchronization/mutex.h"

namespace dynamem::server {

class WorkQueue {
 public:
  // `threads` >= 1, `max_queued` >= 1.
  explicit WorkQueue(int threads, size_t max_queued = 4096);
  WorkQueue(const WorkQueue&) = delete;
  WorkQueue& operator=(const WorkQueue&) = delete;
  ~WorkQueue();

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

#endif  // DYNAMEM_SERVER_SERVICE_WORK_QUEUE_H_
