// DaemonMetrics: what the daemon exposes besides its RPCs (rpc_metrics.h), each read at the
// scrape where it lives: every session's counters (Session::Stats) and whether a failed commit
// stopped it, the store's group commits (latency and rows, fed by StoreOptions::on_commit), the
// checkpoints' durations (SessionManager), the process' resident memory and start time.
//
// Borrows the manager and the RPC metrics given to Register (they must outlive every scrape).
// Thread-safe.
#ifndef DYNAMEM_SERVER_SERVICE_DAEMON_METRICS_H_
#define DYNAMEM_SERVER_SERVICE_DAEMON_METRICS_H_

#include <cstddef>

#include "absl/time/time.h"
#include "server/ops/metrics.h"
#include "server/service/rpc_metrics.h"
#include "server/session/session_manager.h"

namespace dynamem::server {

class DaemonMetrics {
 public:
  DaemonMetrics();

  // A group commit of the store: for StoreOptions::on_commit.
  void OnCommit(absl::Duration commit, size_t rows);
  // Adds the collectors of the RPCs, the sessions, the store, the checkpoints and the process.
  void Register(ops::MetricsRegistry& registry, SessionManager* manager, const RpcMetrics* rpc);

 private:
  const absl::Time start_;
  ops::Histogram commit_seconds_;
  ops::Histogram commit_rows_;
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_DAEMON_METRICS_H_
