// RpcMetrics: every gRPC call the daemon serves, counted by method and status code with its
// duration (a stream's whole life), through a server interceptor, so that no handler counts
// itself. A call that ends with an error is logged at warning level as `request_refused` with
// the method, the code, the refused field and reason (the status details) and the message, at
// most `refusal_burst` lines of one method and code every `refusal_interval` (ops::LogLimiter;
// the next line says how many were dropped); the metadata, and so a token, is never read. Calls
// that end without a status (the client went away first) are not counted.
//
// The service and the daemon's main share it: the factory borrows it (it must outlive the
// server). Thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_RPC_METRICS_H_
#define DYNAMEM_SERVER_SERVICE_RPC_METRICS_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "grpcpp/support/server_interceptor.h"
#include "grpcpp/support/status.h"
#include "server/ops/log.h"
#include "server/ops/metrics.h"

namespace dynamem::server {

class RpcMetrics {
 public:
  explicit RpcMetrics(ops::LogLimiter::Options refusal_log = {},
                      std::function<absl::Time()> now = absl::Now)
      : refusal_log_(refusal_log, std::move(now)) {}

  // `method`: gRPC's full name, "/dynamem.v1.Dynamem/Control".
  void Record(const std::string& method, const grpc::Status& status, absl::Duration duration);
  // dynamem_rpc_total{method,code} and dynamem_rpc_duration_seconds{method}.
  void Collect(ops::Exposition& out) const;

  // An interceptor factory for grpc::ServerBuilder's experimental().SetInterceptorCreators.
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> InterceptorFactory();

  // Logs a call that ended with `status` as `request_refused`, within the limiter's rate.
  void LogRefused(const std::string& method, const grpc::Status& status);

 private:
  mutable absl::Mutex mu_;
  absl::flat_hash_map<std::pair<std::string, int>, uint64_t> calls_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, std::unique_ptr<ops::Histogram>> durations_ ABSL_GUARDED_BY(mu_);
  ops::LogLimiter refusal_log_;
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_RPC_METRICS_H_
