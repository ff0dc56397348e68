// SessionManager: the daemon's sessions, by id and by name, over the Store: it creates, finds and
// deletes sessions, brings every stored session back at start-up (options, the memory replayed
// from the log, the agent from its latest checkpoint), checkpoints the agents periodically and at
// shutdown, and carries out snapshots, restores, export and import, each as a consistent cut of
// a session (Session::TakeCut).
//
// What a crash costs: every committed transition survives (the memory is complete after a
// restart); the agent comes back as of its latest checkpoint, so the value-function updates made
// since (at most checkpoint_interval of learning) are lost, and episodes in progress restart.
// A session stopped by an append that failed to commit (a full disk; Session) costs the same:
// the checkpoint thread reloads it from the store as a restart would, within a second of the
// store taking writes again.
//
// Owns the sessions; borrows the Store (it must outlive the manager). Thread-safe.
#ifndef DYNAMEM_SERVER_SESSION_SESSION_MANAGER_H_
#define DYNAMEM_SERVER_SESSION_SESSION_MANAGER_H_

#include <atomic>
#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/rl/transition.h"
#include "proto/convert/stored_options.h"
#include "server/ops/metrics.h"
#include "server/session/manager_calls.h"
#include "server/session/session.h"
#include "server/store/store.h"

namespace dynamem::server {

struct SessionManagerOptions {
  // How often agents that learned something are checkpointed. Default 30 s. > 0.
  absl::Duration checkpoint_interval = absl::Seconds(30);
  // At most this many sessions, counted on every path that makes one (create, restore into a
  // new session, import). Default 1000.
  int max_sessions = 1000;
  // The most a create or an import may give options.agent.planning.time_us (a plan holds the
  // session's learning for its own client's next step). Default 1 s. > 0.
  absl::Duration max_planning_time = absl::Seconds(1);
  // A create's capacity when its options give none, and the most a create or an import may
  // give options.model.capacity (CapacityLimits' defaults: 100000 and 10^7).
  CapacityLimits capacity;
  // The most bytes every session's memory and weights may take together, as Session estimates
  // them, with the largest agent's weights counted once more (the state a checkpoint, snapshot
  // or restore encodes while it runs, one at a time): a create, restore or import whose
  // session would pass it, and an Ingest or Control that would grow a memory not yet full once
  // they are at it, are refused. 0 (the default): no budget.
  uint64_t memory_budget_bytes = 0;
  // Client ids of a session not seen for this long (and no stream holds them, everything they
  // sent durable) are forgotten, in memory and on disk: their watermark is kept until then.
  // Checked every second. Default infinite: never.
  absl::Duration client_ttl = absl::InfiniteDuration();
};

class SessionManager {
 public:
  // Loads every stored session and starts the checkpoint thread. A stored session found damaged
  // (DATA_LOSS: a row failing its checksum, a log shorter than acknowledged, an agent state that
  // does not decode) is quarantined: it is not served, and left in the store as it is. Any other
  // failure to load one (options from a newer version) is an error naming it: the daemon does
  // not start rather than serve without it.
  static absl::StatusOr<std::unique_ptr<SessionManager>> Open(Store* store,
                                                              const SessionManagerOptions& options);
  // Stops the checkpoint thread; call CheckpointAll first for a clean shutdown.
  ~SessionManager();

  // Errors name the fields of the API's request (name, options..., request_id).
  absl::StatusOr<std::shared_ptr<Session>> Create(const NewSession& request);
  // INVALID_ARGUMENT when `ref` names nothing; NOT_FOUND naming it when unknown; DATA_LOSS
  // (SESSION_QUARANTINED) naming the finding for a quarantined session.
  absl::StatusOr<std::shared_ptr<Session>> Find(const SessionRef& ref,
                                                absl::string_view field = "session") const;
  std::vector<std::shared_ptr<Session>> List() const;
  // The quarantined sessions, by name. Delete removes one from the store; RestoreSnapshot with
  // `replace` naming it replaces its content and serves it again.
  std::vector<QuarantinedSession> Quarantined() const;
  absl::Status Delete(const SessionRef& ref);
  // Repairs a quarantined session (Store::RepairSession) and serves it again: the repaired
  // session with what was dropped. FAILED_PRECONDITION for a session that is not quarantined,
  // and (from the store) for one whose own row is damaged.
  struct Repaired {
    std::shared_ptr<Session> session;
    RepairReport report;
    std::string finding;  // what the quarantine named
  };
  absl::StatusOr<Repaired> Repair(const SessionRef& ref);

  // The background check: Store::Check, then every served session that a finding names (its
  // row, log, checkpoint, watermarks or log start) is quarantined as Open quarantines one found
  // damaged at start: its open streams and its calls answer DATA_LOSS (SESSION_QUARANTINED)
  // naming the finding, and the store keeps it as it is. Returns the findings; counted in
  // check_counters(). Findings of the file as a whole or of snapshots quarantine nothing.
  absl::StatusOr<std::vector<Finding>> CheckStore();
  struct CheckCounters {
    uint64_t checks = 0;       // completed CheckStore runs
    uint64_t findings = 0;     // what they found, summed
    uint64_t quarantined = 0;  // sessions they quarantined
  };
  CheckCounters check_counters() const;

  // The estimated bytes of every session together (Session::estimated_bytes).
  uint64_t EstimatedBytes() const;
  uint64_t memory_budget_bytes() const { return options_.memory_budget_bytes; }
  // RESOURCE_EXHAUSTED (MEMORY_BUDGET_EXCEEDED) when `session`'s memory can still grow and the
  // sessions are at the memory budget: for Ingest and Control to ask before they learn.
  absl::Status CheckMemoryBudget(const Session& session) const;

  // Checkpoints every session that learned since its last checkpoint.
  absl::Status CheckpointAll();
  // Forgets every session's clients idle longer than client_ttl (Session::ExpireClients); the
  // checkpoint thread calls it every second. Returns how many, or the first error.
  absl::StatusOr<size_t> ExpireClients();
  // Reloads every session stopped by a failed append (Session::store_fault) from the store, as a
  // restart would: the log, the latest checkpoint, the clients' watermarks. Streams on the old
  // session end ABORTED (a break: the client library reconnects and resends). A session stays
  // stopped while the store cannot take a write (Store::ProbeWrite: the disk still full) or its
  // reload fails. The checkpoint thread calls it every second; returns the first error.
  absl::Status ReloadStopped();

  absl::StatusOr<SnapshotInfo> CreateSnapshot(const NewSnapshot& request);
  absl::StatusOr<std::vector<SnapshotInfo>> ListSnapshots();  // by name
  absl::StatusOr<std::shared_ptr<Session>> RestoreSnapshot(const SnapshotRestore& request);
  absl::Status DeleteSnapshot(absl::string_view snapshot);

  // An export of a session as of a consistent cut: its header and agent state, then its log up
  // to the cut (from its start, for a compacted log), read from the store a batch at a time (at
  // most kChunkTransitions transitions and about kChunkBytes), so that an export holds one batch
  // of the log, never the whole; the session's log is not compacted while a cursor is open.
  // Borrows the manager and its store (the manager must outlive it). Not thread-safe: one reader.
  class ExportCursor {
   public:
    ~ExportCursor();
    ExportCursor(const ExportCursor&) = delete;
    ExportCursor& operator=(const ExportCursor&) = delete;
    // The header without the agent state, which agent_state() holds.
    const SessionHeader& header() const { return header_; }
    const std::string& agent_state() const { return agent_state_; }
    // The next batch in log order; empty once the log up to the cut is read. ABORTED
    // (SESSION_CLOSED) when the session was replaced or deleted since the cut (the log would
    // not be the one the header's agent learned from).
    absl::StatusOr<std::vector<Transition>> Next();

   private:
    friend class SessionManager;
    ExportCursor(SessionManager* manager, std::shared_ptr<Session> session);
    absl::Status CheckOpen() const;
    SessionManager* const manager_;
    Store* const store_;
    const std::shared_ptr<Session> session_;
    SessionHeader header_;
    std::string agent_state_;
    int64_t next_ = 0;  // the log index of the next batch (from the log's start)
    int64_t end_ = 0;   // the cut
  };
  absl::StatusOr<std::unique_ptr<ExportCursor>> BeginExport(const SessionRef& ref);
  // A new session from an export's header and its log, the `staged` transitions that the
  // import stream checked as Ingest does and staged in the store's `staging` area
  // (Store::Stage), errors naming the header's fields; stored with header.options' defaults
  // written out as Create stores them. The caller drops the staging area on failure.
  absl::StatusOr<std::shared_ptr<Session>> Import(const SessionHeader& header, int64_t staging,
                                                  uint64_t staged);
  // For an import as its transitions arrive: RESOURCE_EXHAUSTED (MEMORY_BUDGET_EXCEEDED) when a
  // session of `options` holding `rows` transitions would take the sessions past the memory
  // budget; the errors of Session::PlannedBytes (naming header.options).
  absl::Status CheckImportFits(absl::string_view name, absl::string_view options,
                               uint64_t rows) const;

  // The store it borrows (BackupDatabase copies its file).
  Store& store() const { return *store_; }

  // An export's batch of the log holds at most this many transitions, and stops growing once
  // its values take this many bytes.
  static constexpr int kChunkTransitions = 4096;
  static constexpr size_t kChunkBytes = size_t{1} << 20;

  // How long each successful checkpoint took, seconds (the daemon's metrics).
  const ops::Histogram& checkpoint_seconds() const { return checkpoint_seconds_; }

 private:
  SessionManager(Store* store, const SessionManagerOptions& options);
  // A session from a record, its memory replayed by `read_log` and its agent restored from
  // `agent_state`: the same path for start-up, restore and import.
  // `record` holds the options.
  // `start`: where the log read starts (Session::Replay).
  absl::StatusOr<std::unique_ptr<Session>> Build(
      const SessionRecord& record,
      const std::function<
          absl::Status(const std::function<absl::Status(int64_t, const Transition&)>&)>& read_log,
      absl::string_view agent_state, const LogStart& start = LogStart());
  // A stored session as Open loads it: Build over its log and checkpoint, then its watermarks.
  absl::StatusOr<std::unique_ptr<Session>> Load(const SessionRecord& record);
  absl::Status Checkpoint(Session& session);
  // RestoreSnapshot's paths, admin_mu_ held: into a new session, over a served one, over a
  // quarantined one. `snapshot` is GetSnapshot's, `start` its log's.
  absl::StatusOr<std::shared_ptr<Session>> RestoreIntoNew(const SnapshotRestore& request,
                                                          SnapshotRecord& snapshot,
                                                          const LogStart& start);
  absl::StatusOr<std::shared_ptr<Session>> ReplaceServed(const SnapshotRestore& request,
                                                         SnapshotRecord& snapshot,
                                                         const LogStart& start);
  absl::StatusOr<std::shared_ptr<Session>> ReplaceQuarantined(const QuarantinedSession& quarantined,
                                                              const SnapshotRestore& request,
                                                              SnapshotRecord& snapshot,
                                                              const LogStart& start);
  // Build of `record` over the snapshot's log and agent state, with its counters. The agent
  // state is released from `snapshot` once the agent holds it.
  absl::StatusOr<std::unique_ptr<Session>> BuildFromSnapshot(const SessionRecord& record,
                                                             SnapshotRecord& snapshot,
                                                             const LogStart& start);
  // The session that the call with `request_id` created or restored, for its retry (null when
  // none has it; an empty request_id is none). INVALID_ARGUMENT (REQUEST_ID_REUSED) when that
  // session, or the one a call still in flight with it is making (Reservation), is not `name`:
  // the request_id was used for another call; ABORTED (REQUEST_IN_PROGRESS, with a retry delay)
  // when a call with it for `name` is still in flight. Checks the request_id's form (`field`).
  absl::StatusOr<std::shared_ptr<Session>> Retried(absl::string_view request_id,
                                                   absl::string_view name,
                                                   absl::string_view field) const;
  absl::StatusOr<std::shared_ptr<Session>> RetriedLocked(absl::string_view request_id,
                                                         absl::string_view name,
                                                         absl::string_view field) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Gives `session` the client numbering the store has for it.
  absl::Status SetWatermarks(Session& session);
  void Register(std::shared_ptr<Session> session) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The quarantined session `ref` names, if one does.
  std::optional<QuarantinedSession> FindQuarantined(const SessionRef& ref) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // A new session's name, its request_id, its place under max_sessions and its planned bytes
  // under the memory budget, held from the first check of a create, restore or import to its
  // Register (Commit) or its failure (the destructor): the limits hold on every path at once,
  // two calls cannot both take a name or a request_id, and concurrent calls cannot each pass the
  // budget alone.
  class Reservation {
   public:
    ~Reservation();
    // Registers the session built for the reserved name.
    void Commit(std::shared_ptr<Session> session);

   private:
    friend class SessionManager;
    Reservation(SessionManager* manager, std::string name)
        : manager_(manager), name_(std::move(name)) {}
    SessionManager* const manager_;
    const std::string name_;
    bool committed_ = false;
  };
  // What a create, restore into a new session or import asks Reserve for.
  struct Claim {
    std::string name;
    absl::string_view field;  // the name's field
    std::string request_id;   // empty: none
    absl::string_view request_field;
    uint64_t bytes = 0;         // Session::PlannedBytes of the session to be made
    uint64_t weight_bytes = 0;  // its Session::PlannedWeightBytes
  };
  // A reservation, or (reservation null) the session that a finished call with the claim's
  // request_id made: the answer to its retry.
  struct Reserved {
    std::unique_ptr<Reservation> reservation;
    std::shared_ptr<Session> retried;
  };
  // Checks, in one step: the request_id as Retried does, then ALREADY_EXISTS (SESSION_EXISTS)
  // naming `field` when the name is taken or reserved; RESOURCE_EXHAUSTED (QUOTA_EXCEEDED) at
  // max_sessions; RESOURCE_EXHAUSTED (MEMORY_BUDGET_EXCEEDED) when the sessions, the
  // reservations in flight and claim.bytes together pass the memory budget.
  absl::StatusOr<Reserved> Reserve(const Claim& claim);
  // The estimated bytes of the sessions and of the reservations in flight, and once more the
  // largest weights among them: checkpoints, snapshots and restores run one at a time
  // (admin_mu_), and each holds one agent's state encoded besides the sessions. Read without
  // the lock (every Control step and Ingest batch asks); exact under it.
  uint64_t CommittedBytes() const { return registered_bytes_->load() + pending_bytes_.load(); }
  // Sets pending_bytes_ from reserved_ and by_id_; after every change of either.
  void RecountLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Takes the session `id` out of by_id_ and by_name_, and out of the estimate.
  void UnregisterLocked(int64_t id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  struct InFlight;  // a reservation, below
  // reserved_[name] = in_flight, or its erasure, recounted.
  void AddReservedLocked(std::string name, InFlight in_flight) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void EraseReservedLocked(absl::string_view name) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Reserve for a restore over the session `name`: the request_id as Retried checks it, then
  // RESOURCE_EXHAUSTED (MEMORY_BUDGET_EXCEEDED) when a session of `planned` bytes in place of
  // the `replaced` bytes of the old one would take the sessions, with the reservations in
  // flight, past the memory budget. Reserves what it adds, held until the new session is
  // registered (Commit, which also takes a quarantined one out of quarantine) or the restore
  // fails; it does not count against max_sessions.
  absl::StatusOr<Reserved> ReserveReplace(absl::string_view name, absl::string_view request_id,
                                          uint64_t planned, uint64_t weight_bytes,
                                          uint64_t replaced);
  void CheckpointLoop();

  Store* const store_;
  const SessionManagerOptions options_;
  mutable absl::Mutex mu_;
  absl::flat_hash_map<int64_t, std::shared_ptr<Session>> by_id_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, int64_t> by_name_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, QuarantinedSession> quarantined_ ABSL_GUARDED_BY(mu_);
  // By name, see Reservation.
  struct InFlight {
    std::string request_id;
    uint64_t bytes = 0;
    uint64_t weight_bytes = 0;
    bool replaces = false;  // a restore over an existing session (ReserveReplace)
  };
  absl::flat_hash_map<std::string, InFlight> reserved_ ABSL_GUARDED_BY(mu_);
  // The estimated bytes of the sessions in by_id_, which count themselves in (Session::CountInto).
  const std::shared_ptr<std::atomic<uint64_t>> registered_bytes_ =
      std::make_shared<std::atomic<uint64_t>>(0);
  // The reservations' bytes and the largest weights among the sessions and the reservations.
  std::atomic<uint64_t> pending_bytes_{0};
  // The open ExportCursors of each session, by id: its log is not compacted meanwhile.
  absl::flat_hash_map<int64_t, int> exports_ ABSL_GUARDED_BY(mu_);
  CheckCounters check_counters_ ABSL_GUARDED_BY(mu_);
  // Serializes snapshot, restore, import, delete and checkpoints against each other.
  absl::Mutex admin_mu_;
  absl::Mutex stop_mu_;
  bool stop_ ABSL_GUARDED_BY(stop_mu_) = false;
  ops::Histogram checkpoint_seconds_{ops::LatencyBuckets()};
  // The cause last logged for each stopped session, so that a reload poll logs only changes.
  absl::flat_hash_map<int64_t, std::string> stop_reported_ ABSL_GUARDED_BY(admin_mu_);
  std::thread checkpointer_;
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_SESSION_SESSION_MANAGER_H_
