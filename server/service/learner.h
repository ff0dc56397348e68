// Learner: the threads on which the service runs the learning of answered Control steps, off
// gRPC's callback threads. gRPC runs a reaction on the thread that completed the operation, and
// in-process that thread also moves other calls' bytes; a reaction that learns for tens of
// microseconds there delays the answer it has just written (measured in bench/service_bench:
// 1.5x the echo's latency with the learning inline, 1.2x with it here, for a client that waits
// between steps as a robot does). The gRPC performance guide says the same: do not block in
// reactions.
//
// A fixed number of threads take posted closures in order; the closures of one session are
// serialised by the session itself. Owns its threads: the destructor runs what was posted, then
// joins them. Thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_LEARNER_H_
#define DYNAMEM_SERVER_SERVICE_LEARNER_H_

#include <deque>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/any_invocable.h"
#include "absl/synchronization/mutex.h"

namespace dynamem::server {

class Learner {
 public:
  // `threads` >= 1.
  explicit Learner(int threads);
  Learner(const Learner&) = delete;
  Learner& operator=(const Learner&) = delete;
  ~Learner();

  void Post(absl::AnyInvocable<void() &&> work);

 private:
  void Run();

  absl::Mutex mu_;
  std::deque<absl::AnyInvocable<void() &&>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_LEARNER_H_
