// DynamemService: the dynamem.v1.Dynamem gRPC service over the SessionManager, on gRPC's callback
// API (the performance guide's advice for servers with many streams). Each handler works only on
// the session it names, so a request never waits for the learning work of another session; a
// Control stream answers each observation as soon as its action is chosen and has the step
// learned on a WorkQueue's threads meanwhile (Session's "answer first, learn after"), and an
// Ingest stream acknowledges each batch once the store has committed it, reading on meanwhile.
// The unary calls that write the store or compute over many queries (creates, deletes,
// snapshots, Predict, LeadIn) run on a second WorkQueue's threads, so that they never hold up
// the streams' reactions on gRPC's callback threads.
//
// With an Authorizer, every call is checked at its start against the bearer token it carries
// (server/service/auth.h): the role its method needs, on every session it names (a stream: its
// first message), before it touches anything; ListSessions and ListSnapshots list only what
// the token may read. Without one, anyone may call anything.
//
// Borrows the manager and the authorizer (they must outlive the gRPC server); owns the
// WorkQueues (their destructors run the work still posted, so destroy the service after the
// server and before the manager and the store). Thread-safe. Built without a manager, it answers
// every call UNAVAILABLE (LOADING) until Serve hands it one, so that the daemon can listen while it
// loads its sessions; after BeginShutdown, new calls and new stream messages are answered
// UNAVAILABLE (SHUTTING_DOWN) so that the server can drain, and AwaitNoCalls tells when it has.
#ifndef DYNAMEM_SERVER_SERVICE_DYNAMEM_SERVICE_H_
#define DYNAMEM_SERVER_SERVICE_DYNAMEM_SERVICE_H_

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "proto/convert/replica.h"
#include "server/service/auth.h"
#include "server/service/work_queue.h"
#include "server/session/session_manager.h"

namespace dynamem::server {

// What the service takes of the daemon at most.
struct ServiceLimits {
  // Control and Ingest streams open at once, over every connection; the next one is refused
  // RESOURCE_EXHAUSTED (QUOTA_EXCEEDED) before it reads anything. Default 10000. >= 1.
  int max_streams = 10000;
  // Threads for the unary calls that wait on the store or compute for long; more than the
  // cores, since most of them wait on the disk. Default 4. >= 1.
  int call_threads = 4;
};

class DynamemService final : public v1::Dynamem::CallbackService {
 public:
  // `manager`: null until Serve. `learning_threads`: the threads that learn the answered steps
  // (default: one per core). `authorizer`: null checks no tokens.
  explicit DynamemService(SessionManager* manager,
                          int learning_threads = std::thread::hardware_concurrency(),
                          const Authorizer* authorizer = nullptr, ServiceLimits limits = {})
      : manager_(manager),
        authorizer_(authorizer),
        limits_(limits),
        learning_queue_(learning_threads),
        call_queue_(limits.call_threads) {}

  // From now on the calls are served by `manager` (once: the service was built without one).
  void Serve(SessionManager* manager) { manager_.store(manager, std::memory_order_release); }
  // New calls are refused and streams end (UNAVAILABLE, "shutting down") at their next message.
  void BeginShutdown() { shutting_down_ = true; }
  // OK while calls are served; UNAVAILABLE (LOADING) before Serve and (SHUTTING_DOWN) after
  // BeginShutdown. Every call checks it before anything else.
  absl::Status Availability() const;
  // Waits until no call is in flight or `timeout` has passed; true if none is. After
  // BeginShutdown this is the drain: the server can then stop at once (grpc::Server::Shutdown
  // with a deadline waits it out whenever a client is connected, even an idle one).
  bool AwaitNoCalls(absl::Duration timeout);
  // Only for a call that found the service available.
  SessionManager& manager() { return *manager_.load(std::memory_order_acquire); }

  // The daemon's place in its fleet of replicas (docs/scaling.md; default: the only one), set
  // by dynamemd's flags and by the SetReplica RPC. `place` must pass CheckReplicaPlace (a
  // leaving place allowed).
  ReplicaPlace replica() const;
  void set_replica(const ReplicaPlace& place);
  // From then on the SetReplica RPC records each place it sets beside the database at
  // `db_path`, with the daemon's `flags` (replica_record.h), before it answers.
  void RecordReplicaAt(std::string db_path, const ReplicaPlace& flags);
  // Whether this replica serves `method` on the session `name` ("": no one session): OK if it
  // owns the name; for a session it holds but another replica owns (one being moved there), OK
  // for the calls that read, export or delete it and UNAVAILABLE (SESSION_MOVING, with a retry
  // delay) for those that would change it; FAILED_PRECONDITION (WRONG_REPLICA, naming the
  // owner) for any other name.
  absl::Status CheckServed(Method method, const std::string& name);
  // A number for each stream, unique in the daemon's life (Session::Attach).
  uint64_t NextStreamId() { return ++streams_; }
  WorkQueue& learning_queue() { return learning_queue_; }
  WorkQueue& call_queue() { return call_queue_; }

  // What a call touches, for Authorize: its method, the sessions it names, and the snapshot
  // whose session it reads or deletes ("" for none).
  struct Access {
    Method method;
    std::vector<v1::SessionRef> sessions;
    std::string snapshot;
  };
  // The caller of `context` if its token allows `access`: UNAUTHENTICATED without a known
  // token, PERMISSION_DENIED naming the role needed (and the session) outside its rights, or
  // the error of finding a session named by id. Caller::Anyone() without an authorizer.
  absl::StatusOr<Caller> Authorize(const grpc::CallbackServerContext& context,
                                   const Access& access);

  // Counts one call in flight for its lifetime: a member of each call's reactor.
  class InFlight {
   public:
    explicit InFlight(DynamemService* service);
    ~InFlight();
    InFlight(const InFlight&) = delete;
    InFlight& operator=(const InFlight&) = delete;

   private:
    DynamemService* const service_;
  };

  // Holds one of the ServiceLimits::max_streams for its lifetime, if one was free: a member of
  // each Control and Ingest reactor, which finishes at once when it got none.
  class StreamSlot {
   public:
    explicit StreamSlot(DynamemService* service);
    ~StreamSlot();
    StreamSlot(const StreamSlot&) = delete;
    StreamSlot& operator=(const StreamSlot&) = delete;
    // OK, or RESOURCE_EXHAUSTED naming the limit.
    const absl::Status& status() const { return status_; }

   private:
    DynamemService* const service_;
    absl::Status status_;
  };

  grpc::ServerUnaryReactor* CreateSession(grpc::CallbackServerContext* context,
                                          const v1::CreateSessionRequest* request,
                                          v1::Session* response) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* context,
                                       const v1::GetSessionRequest* request,
                                       v1::Session* response) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* context,
                                         const v1::ListSessionsRequest* request,
                                         v1::ListSessionsResponse* response) override;
  grpc::ServerUnaryReactor* DeleteSession(grpc::CallbackServerContext* context,
                                          const v1::DeleteSessionRequest* request,
                                          v1::DeleteSessionResponse* response) override;
  grpc::ServerUnaryReactor* RepairSession(grpc::CallbackServerContext* context,
                                          const v1::RepairSessionRequest* request,
                                          v1::RepairSessionResponse* response) override;
  grpc::ServerBidiReactor<v1::ControlRequest, v1::ControlResponse>* Control(
      grpc::CallbackServerContext* context) override;
  grpc::ServerBidiReactor<v1::IngestRequest, v1::IngestResponse>* Ingest(
      grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* Act(grpc::CallbackServerContext* context, const v1::ActRequest* request,
                                v1::ActResponse* response) override;
  grpc::ServerUnaryReactor* Predict(grpc::CallbackServerContext* context,
                                    const v1::PredictRequest* request,
                                    v1::PredictResponse* response) override;
  grpc::ServerUnaryReactor* LeadIn(grpc::CallbackServerContext* context,
                                   const v1::LeadInRequest* request,
                                   v1::LeadInResponse* response) override;
  grpc::ServerUnaryReactor* GetStats(grpc::CallbackServerContext* context,
                                     const v1::GetStatsRequest* request,
                                     v1::Stats* response) override;
  grpc::ServerUnaryReactor* GetClient(grpc::CallbackServerContext* context,
                                      const v1::GetClientRequest* request,
                                      v1::ClientState* response) override;
  grpc::ServerUnaryReactor* CreateSnapshot(grpc::CallbackServerContext* context,
                                           const v1::CreateSnapshotRequest* request,
                                           v1::Snapshot* response) override;
  grpc::ServerUnaryReactor* ListSnapshots(grpc::CallbackServerContext* context,
                                          const v1::ListSnapshotsRequest* request,
                                          v1::ListSnapshotsResponse* response) override;
  grpc::ServerUnaryReactor* RestoreSnapshot(grpc::CallbackServerContext* context,
                                            const v1::RestoreSnapshotRequest* request,
                                            v1::Session* response) override;
  grpc::ServerUnaryReactor* DeleteSnapshot(grpc::CallbackServerContext* context,
                                           const v1::DeleteSnapshotRequest* request,
                                           v1::DeleteSnapshotResponse* response) override;
  grpc::ServerWriteReactor<v1::SessionChunk>* ExportSession(
      grpc::CallbackServerContext* context, const v1::ExportSessionRequest* request) override;
  grpc::ServerReadReactor<v1::SessionChunk>* ImportSession(grpc::CallbackServerContext* context,
                                                           v1::Session* response) override;
  grpc::ServerUnaryReactor* GetReplica(grpc::CallbackServerContext* context,
                                       const v1::GetReplicaRequest* request,
                                       v1::Replica* response) override;
  grpc::ServerUnaryReactor* SetReplica(grpc::CallbackServerContext* context,
                                       const v1::SetReplicaRequest* request,
                                       v1::Replica* response) override;

  // What GetServerInfo reports besides the versions: the daemon's features (sorted) and its
  // start. Call before the server starts.
  void SetServerInfo(std::vector<std::string> features, absl::Time started) {
    features_ = std::move(features);
    started_ = started;
  }
  grpc::ServerUnaryReactor* GetServerInfo(grpc::CallbackServerContext* context,
                                          const v1::GetServerInfoRequest* request,
                                          v1::ServerInfo* response) override;
  grpc::ServerWriteReactor<v1::BackupDatabaseResponse>* BackupDatabase(
      grpc::CallbackServerContext* context, const v1::BackupDatabaseRequest* request) override;

 private:
  std::atomic<SessionManager*> manager_;
  const Authorizer* const authorizer_;
  const ServiceLimits limits_;
  std::atomic<int> open_streams_{0};
  std::atomic<bool> shutting_down_{false};
  std::atomic<uint64_t> streams_{0};
  absl::Mutex calls_mu_;
  int calls_ ABSL_GUARDED_BY(calls_mu_) = 0;
  mutable absl::Mutex replica_mu_;
  ReplicaPlace replica_ ABSL_GUARDED_BY(replica_mu_);
  std::string replica_db_path_ ABSL_GUARDED_BY(replica_mu_);  // "": SetReplica records nothing
  ReplicaPlace replica_flags_ ABSL_GUARDED_BY(replica_mu_);
  WorkQueue learning_queue_;
  WorkQueue call_queue_;
  std::vector<std::string> features_;  // constant once serving
  absl::Time started_ = absl::Now();   // constant once serving
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SERVICE_DYNAMEM_SERVICE_H_
