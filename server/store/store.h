// Store: dynamemd's persistence, one SQLite file (WAL) holding every session's durable content:
// its options, its append-only log of real transitions, per-client watermarks for deduplication
// and its latest agent checkpoint; and named snapshots, point-in-time copies of a session that
// survive the session's deletion. Appends are group-committed by a writer thread.
//
// Ownership: the Store owns its two SQLite connections and the writer thread; the caller owns the
// Store. Records are returned by value. Options and agent states are opaque bytes to the store.
// Thread safety: every method may be called from any thread at any time, until the destructor
// starts. An Append's `done` runs on the writer thread: it should be quick (the next group waits
// for it) and must not call the methods that flush (Flush, DeleteSession, PutCheckpoint,
// CreateSnapshot, ReplaceSessionFromSnapshot: they would wait for the writer forever). The `fn`
// of ReadLog / ReadSnapshotLog runs on the caller's thread with the read connection held: it must
// not call into the Store.
#ifndef DYNAMEM_SERVER_STORE_STORE_H_
#define DYNAMEM_SERVER_STORE_STORE_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/functional/function_ref.h"
#include "absl/random/random.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/rl/transition.h"
#include "server/store/log_marks.h"

namespace dynamem::server {

namespace sqlite {
class Connection;
}  // namespace sqlite

// How a commit reaches the disk (the file is always in WAL mode).
enum class Durability {
  // PRAGMA synchronous=NORMAL: a commit survives a crash of the process, not of the machine (the
  // WAL is synced at checkpoints only).
  kNormal,
  // PRAGMA synchronous=FULL: the WAL is synced at every commit; survives a power loss.
  kFull,
};

struct StoreOptions {
  // The SQLite file, created if missing (its folder must exist). Required; not ":memory:" (the
  // store opens the file twice).
  std::string path;
  Durability durability = Durability::kNormal;
  // The longest an appended batch waits for its group commit to start: the writer holds a group
  // open this long after its first append, for more appends to share the commit. Zero (the
  // default) commits as soon as the writer is free; appends that arrive during a commit share the
  // next one, so groups grow with the load by themselves. A delay only lowered the rate in every
  // configuration of bench/store_bench.cc (10 ms: one client waiting for each ack of 100 rows
  // gets 100 rows per 10 ms). >= 0, finite.
  absl::Duration commit_delay = absl::ZeroDuration();
  // A group is committed at once when this many rows wait, and holds at most about this many
  // rows (a single larger append is committed alone). >= 1.
  size_t max_group_rows = 50000;
  // Called on the writer thread after each group commit with how long the commit took and how
  // many rows it held (the daemon's metrics); quick, and it must not call the store. Default none.
  std::function<void(absl::Duration commit, size_t rows)> on_commit;
  // Backpressure: an Append waits while this many rows wait for the writer (besides the group
  // being committed), so that a slow disk slows the appending clients rather than growing the
  // queue; an append into an empty queue is taken whatever its size. >= max_group_rows.
  // Default 200000.
  size_t max_queued_rows = 200000;

  // Checks every field; the message names the field and its allowed range.
  absl::Status Validate() const;
};

// The log's rows are core's Transition (core/rl/transition.h). Non-finite numbers are the caller's
// to reject; the store keeps whatever doubles it is given, except a NaN reward, which SQLite
// cannot store (the append fails).
using dynamem::Transition;

struct SessionRecord {
  int64_t id = 0;  // assigned by the store at random in [1, 2^63), never reused
  std::string name;
  std::string options;
  int64_t created_unix_micros = 0;
  // Durable transitions: the log is indices [0, log_size), of which a compacted log holds
  // [its start, log_size) (LogStart).
  int64_t log_size = 0;
  // The request_id of the call that created (or last restored) the session; empty: none.
  std::string request_id;
  // OK, or (from ListSessions only) DATA_LOSS naming what is wrong with the session's row: the
  // other fields are then as damaged as the row.
  absl::Status damage;
};

// One thing Store::Check found wrong.
struct Finding {
  std::string table;  // "sessions", "transitions", ...; "file" for what SQLite itself found
  std::string owner;  // the session or snapshot the row belongs to ("session 'a' (id 3)"), if any
  int64_t row = -1;   // the log index, when the row is one of a log's
  std::string what;
  int64_t session = 0;  // the id of the session the row is of (its log, checkpoint...); 0: none
};
// "table, owner, row N: what", for a line of output.
std::string ToString(const Finding& finding);

// What Store::RepairSession dropped.
struct RepairReport {
  int64_t kept_transitions = 0;     // the log's readable part from its start, up to its new size
  int64_t dropped_transitions = 0;  // held, recorded or acknowledged past it
  bool dropped_checkpoint = false;  // damaged, or covering dropped rows
  int64_t dropped_watermarks = 0;   // damaged ones; all of them when rows were dropped
};

// The durable numbering of each client of a session, by client_id.
using ClientWatermarks = std::vector<std::pair<std::string, int64_t>>;

struct CheckpointRecord {
  std::string agent_state;
  int64_t log_size = 0;             // the prefix of the log the agent state covers
  int64_t created_unix_micros = 0;  // 0 on PutCheckpoint: the store sets the time of the put
  // The session's counters as of the agent state (Stats' steps, episodes, ingested).
  int64_t steps = 0;
  int64_t episodes = 0;
  int64_t ingested = 0;
};

// Where a compacted log starts, and what a replay from there needs to rebuild the memory that
// replaying the whole log would (PutCheckpoint's trim; Session::Replay). A log never compacted
// starts at 0 with nothing else. A snapshot of a compacted session keeps its log start.
struct LogStart {
  int64_t index = 0;  // the first log index held: the rows before it are gone
  // What the transitions before `index` left in a memory: how many were exact repeats of a
  // stored one (not stored again), and the least and largest reward among them.
  int64_t repeats = 0;
  double reward_min = std::numeric_limits<double>::infinity();
  double reward_max = -std::numeric_limits<double>::infinity();
  // Ascending log indices >= index of transitions that were exact repeats when they were
  // learned: a replay counts them as repeats without storing them, since the transition they
  // repeated may be among the rows gone.
  std::vector<int64_t> repeated;
};

// Stats' steps, episodes and ingested of a session, as a snapshot keeps them.
struct SessionCounters {
  int64_t steps = 0;
  int64_t episodes = 0;
  int64_t ingested = 0;
};

// A session to be made of an import's staged rows (Store::CreateSessionFromStaging).
struct StagedSession {
  int64_t staging = 0;  // Store::BeginStaging's id
  int64_t size = 0;     // the staged rows, indices [0, size): the new session's log
  std::string name;
  std::string options;
  std::string request_id;  // empty: none
  // What rows before the log left in the memory (start.index must be 0); none by default.
  LogStart start;
};

struct SnapshotRecord {
  int64_t id = 0;  // assigned by the store, never reused
  std::string name;
  std::string session_name;  // the session it was taken of, at the time
  std::string options;
  std::string agent_state;  // left empty by ListSnapshots
  int64_t log_size = 0;
  int64_t created_unix_micros = 0;
  std::string request_id;    // of the call that created it; empty: none
  SessionCounters counters;  // as of its cut; zero in a snapshot of a schema-4 file
};

class Store {
 public:
  // Opens or creates the file, creates or migrates the schema (its version is PRAGMA
  // user_version), runs PRAGMA quick_check, reads the acknowledged log sizes (log_marks.h) and
  // starts the writer thread. FAILED_PRECONDITION, naming the path, for a file that is not a
  // dynamem database or whose schema is newer than this build's, for a folder that another user
  // owns or anyone may write to, and for a file another Store holds (in this process or another:
  // an exclusive flock held until the destructor has closed the file). A new file is created
  // 0600, and SQLite gives its WAL and shared-memory files the same mode. What quick_check
  // finds, and a damaged marks file, do not stop the open: they are open_findings().
  static absl::StatusOr<std::unique_ptr<Store>> Open(const StoreOptions& options);
  // Commits everything appended (running every `done`), then stops the writer thread.
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // What the open found wrong with the file as a whole (quick_check, the marks file), one line
  // each; empty for a sound file. Constant after Open.
  const std::vector<std::string>& open_findings() const { return open_findings_; }
  // Reads every row of every table and checks it: PRAGMA quick_check, each row's checksum, each
  // log's indices against its recorded size, each recorded size against the acknowledged one.
  // Changes nothing; reads in one transaction on a connection of its own, so the store serves
  // meanwhile. The findings, in table order; empty when all is sound. Errors are those of
  // reading (a file SQLite cannot read at all is a finding, not an error).
  absl::StatusOr<std::vector<Finding>> Check();
  // The database file (StoreOptions.path).
  const std::string& path() const { return options_.path; }

  // Sessions. CreateSession: INVALID_ARGUMENT on an empty name, ALREADY_EXISTS on a taken one
  // or on a request_id (non-empty) that a session has already. The same request_id argument of
  // the other methods that create or restore a session or a snapshot is stored with it likewise.
  absl::StatusOr<SessionRecord> CreateSession(absl::string_view name, absl::string_view options,
                                              absl::string_view request_id = "");
  // By name. A session whose row is damaged is listed with its `damage` set.
  absl::StatusOr<std::vector<SessionRecord>> ListSessions();
  absl::StatusOr<SessionRecord> GetSession(int64_t id);  // NOT_FOUND
  // Flushes, then deletes the session with its log, watermarks and checkpoint in one transaction;
  // its snapshots stay. An append of it still queued afterwards fails with NOT_FOUND. NOT_FOUND.
  absl::Status DeleteSession(int64_t id);

  // Group commit: queues `rows` for the end of the session's log and, unless `client_id` is
  // empty, raises the watermark of (session, client_id) to `client_seq` (never lowers it), both
  // in the same transaction. Blocks only while max_queued_rows rows wait for the writer (never
  // when called from a `done`, on the writer's thread). Rows of one session keep their Append order
  // (the order of the calls). `done` runs once, on the writer thread, after the commit (OK) or
  // with the reason it failed: NOT_FOUND for an unknown session or INVALID_ARGUMENT for a NaN
  // reward (that append; the group's others commit), or the status of a failed commit, which
  // fails every append of the group and keeps none of it. After an append of a session fails, every
  // later append of that session fails too, FAILED_PRECONDITION naming the first failure, and
  // stores nothing, until the session is deleted or replaced or the store reopened: a log never
  // holds rows appended after rows it lost, so no watermark passes a lost row (the caller learned
  // those rows and must reload the session from the store). Empty `rows` with a client_id just
  // records the watermark. `done` may be empty.
  void Append(int64_t session, std::string client_id, int64_t client_seq,
              std::vector<Transition> rows, std::function<void(absl::Status)> done);
  // Blocks until every append made before the call is committed or failed and its `done` has
  // run; commits at once rather than after commit_delay. Returns the first failure among the
  // appends it waited for (each also went to its `done`), else OK.
  absl::Status Flush();
  // After an append of `session` failed to commit, the store refuses the session's later appends
  // (FAILED_PRECONDITION naming the first failure) so that no row lands after a lost one; this
  // accepts them again, for a session object reloaded from the log after a Flush (deleting or
  // replacing the session does it too).
  void AcceptAppends(int64_t session);
  // Commits a write that changes nothing: OK when the database can take a write now
  // (RESOURCE_EXHAUSTED on a full disk), so that a session stopped by a failed append is not
  // reloaded only to fail again.
  absl::Status ProbeWrite();
  // The durable watermarks of the session, by client_id. NOT_FOUND.
  absl::StatusOr<ClientWatermarks> Watermarks(int64_t session);
  // Forgets the watermarks of `clients` of the session (client ids that expired), in one
  // transaction; a client without one is skipped. NOT_FOUND for an unknown session.
  absl::Status DeleteWatermarks(int64_t session, const std::vector<std::string>& clients);
  // Calls fn(index, transition) for the session's durable log from index `first` on (from the
  // log's start when `first` is before it; none when `first` >= log_size), in order, in one read
  // transaction; stops at the first non-OK from fn
  // and returns it. NOT_FOUND; INVALID_ARGUMENT on a negative `first`; DATA_LOSS, naming the
  // session and the index, on a row that fails its checksum, a gap in the log, rows past its
  // recorded size, or a recorded size below the acknowledged one (log_marks.h). Every method
  // that reads a row checks its checksum likewise (DATA_LOSS naming the row); the methods that
  // delete or replace a session or delete a snapshot accept a damaged one.
  absl::Status ReadLog(int64_t session, int64_t first,
                       const std::function<absl::Status(int64_t index, const Transition&)>& fn);

  // Makes a damaged session readable again in one transaction, dropping what is not: its log
  // from the first row that fails its checksum or is missing on (and any row past the recorded
  // size), a damaged checkpoint or one covering dropped rows, damaged watermarks, and every
  // watermark when rows were dropped (their clients' numbering no longer matches the log; their
  // resent steps are learned again rather than taken as stored). Flushes first. NOT_FOUND;
  // FAILED_PRECONDITION when the session's own row is damaged (its options cannot be trusted:
  // restore a snapshot into it or delete it).
  absl::StatusOr<RepairReport> RepairSession(int64_t session);

  // Checkpoints. PutCheckpoint flushes, then replaces the session's checkpoint; its log_size must
  // be within [0, the durable log size] (OUT_OF_RANGE). NOT_FOUND for an unknown session, and
  // from GetCheckpoint when the session has none. The checksum of each checkpoint committed is
  // kept in the marks (log_marks.h): GetCheckpoint (and Check) give DATA_LOSS for a checkpoint
  // that is not the one acknowledged last, until a new one is put or RepairSession accepts it.
  //
  // Compaction: with `trim`, the same transaction records `trim` as the log's start
  // (GetLogStart), and the session's log rows before trim->index are deleted after it, in
  // transactions of a bounded number of rows (group commits go on between them), before
  // PutCheckpoint returns; then the freed pages go back to the file system. So a session whose
  // memory has a capacity keeps on disk only the rows its memory still holds. trim->index must
  // be within [the log's current start, checkpoint.log_size] (OUT_OF_RANGE): every row the
  // checkpoint's agent has not learned from stays, and a crash leaves either the old checkpoint
  // with the whole log or the new one with its start (and rows before it, which no read returns
  // and the next compaction deletes).
  absl::Status PutCheckpoint(int64_t session, const CheckpointRecord& checkpoint,
                             const LogStart* trim = nullptr);
  absl::StatusOr<CheckpointRecord> GetCheckpoint(int64_t session);
  // The start of the session's log (index 0 and nothing else when it was never compacted).
  // NOT_FOUND; DATA_LOSS when its record fails its checksum.
  absl::StatusOr<LogStart> GetLogStart(int64_t session);

  // Snapshots. CreateSnapshot flushes, then in one transaction copies the session's log
  // [0, log_size) (OUT_OF_RANGE past the durable log) with the given options, agent bytes and
  // client watermarks (those of the cut: the store's may be ahead of log_size). The agent bytes
  // are written in place, a chunk at a time (the store keeps no copy of them); the record
  // returned leaves them out. INVALID_ARGUMENT on an empty name, ALREADY_EXISTS on a taken one,
  // NOT_FOUND for an unknown session. The other methods give NOT_FOUND for an unknown snapshot
  // name.
  absl::StatusOr<SnapshotRecord> CreateSnapshot(absl::string_view name, int64_t session,
                                                absl::string_view options,
                                                absl::string_view agent_state, int64_t log_size,
                                                const ClientWatermarks& watermarks = {},
                                                absl::string_view request_id = "",
                                                const SessionCounters& counters = {});
  // By name; agent_state is left empty (it can be large: GetSnapshot has it).
  absl::StatusOr<std::vector<SnapshotRecord>> ListSnapshots();
  absl::StatusOr<SnapshotRecord> GetSnapshot(absl::string_view name);
  // As ReadLog, over the snapshot's whole log (from its start: GetSnapshotLogStart).
  absl::Status ReadSnapshotLog(absl::string_view name,
                               const std::function<absl::Status(int64_t, const Transition&)>& fn);
  // As GetLogStart, of the snapshot's log.
  absl::StatusOr<LogStart> GetSnapshotLogStart(absl::string_view name);
  absl::Status DeleteSnapshot(absl::string_view name);

  // Restore, each in one transaction. CreateSessionFromSnapshot: a new session `new_name` with
  // the snapshot's options, log and watermarks, and its agent bytes and counters as the
  // checkpoint (covering the whole log). ReplaceSessionFromSnapshot flushes, then gives the
  // existing session the snapshot's options, log, checkpoint and watermarks (its own are dropped);
  // the session keeps its id, name and creation time, and its old content is gone only if the whole
  // transaction commits. An append racing with the replace lands either before it (and is replaced)
  // or after it (at the end of the snapshot's log).
  absl::StatusOr<SessionRecord> CreateSessionFromSnapshot(absl::string_view snapshot,
                                                          absl::string_view new_name,
                                                          absl::string_view request_id = "");
  absl::StatusOr<SessionRecord> ReplaceSessionFromSnapshot(absl::string_view snapshot,
                                                           int64_t session,
                                                           absl::string_view request_id = "");

  // Imports. An import's log is staged in the database as it arrives, one bounded transaction
  // per batch, so that the daemon never holds all of it; the session is then made of the staged
  // rows in one transaction. Staged rows belong to no session and are never read as a log: they
  // go with CreateSessionFromStaging or DropStaging, and at Open (an import that died with its
  // process). BeginStaging: a new staging area's id, never reused while the store is open.
  int64_t BeginStaging();
  // Stages `rows` as indices [first, first + rows.size()) of `staging`, in one transaction.
  // INVALID_ARGUMENT for a NaN reward; an error naming the constraint for an index staged already.
  absl::Status Stage(int64_t staging, int64_t first, const std::vector<Transition>& rows);
  // As ReadLog, over the rows [0, size) staged in `staging` (DATA_LOSS for a missing one).
  absl::Status ReadStaged(int64_t staging, int64_t size,
                          const std::function<absl::Status(int64_t, const Transition&)>& fn);
  // Drops every row staged in `staging` (none: nothing to do).
  absl::Status DropStaging(int64_t staging);
  // A new session of the rows staged in staged.staging as its whole log (OUT_OF_RANGE unless
  // they are [0, staged.size)), `checkpoint` (log_size <= staged.size, else OUT_OF_RANGE) as its
  // agent's, `watermarks` and staged.start, in one transaction that also drops the staged rows:
  // after a crash the session exists entirely or not at all. ALREADY_EXISTS on a taken name.
  absl::StatusOr<SessionRecord> CreateSessionFromStaging(const StagedSession& staged,
                                                         const CheckpointRecord& checkpoint,
                                                         const ClientWatermarks& watermarks = {});

 private:
  struct PendingAppend {
    int64_t session;
    std::string client_id;
    int64_t client_seq;
    std::vector<Transition> rows;
    std::function<void(absl::Status)> done;
    uint64_t ticket;  // its place in the order of all appends
    absl::Time queued;
  };
  struct FlushWaiter;

  // The database file's descriptor that holds its exclusive flock. Closed last (it is the first
  // member), after the SQLite connections: closing a descriptor of the file drops every fcntl
  // lock the process holds on it, which SQLite's own locks are.
  struct FileLock {
    explicit FileLock(int descriptor) : fd(descriptor) {}
    FileLock(const FileLock&) = delete;
    FileLock& operator=(const FileLock&) = delete;
    ~FileLock();
    const int fd;
  };

  Store(const StoreOptions& options, std::unique_ptr<FileLock> lock,
        std::unique_ptr<sqlite::Connection> writer, std::unique_ptr<sqlite::Connection> reader,
        LogMarks marks, int64_t generation, std::vector<std::string> findings);
  void WriterLoop();
  // Commits `group` on the writer connection; the status of each append, in order. An append
  // whose `refused` entry is not OK is not committed and gets that status.
  std::vector<absl::Status> CommitGroup(const std::deque<PendingAppend>& group,
                                        const std::vector<absl::Status>& refused);
  // Flush for the methods that must follow every earlier append; their own transaction reports
  // what matters to them, and each append's failure went to its `done`.
  void DrainAppends();
  // (session, log size) pairs; a size < 0: the session is gone.
  using LogSizes = std::vector<std::pair<int64_t, int64_t>>;
  // Runs `body` in a write transaction on the read connection, serialized with the writer, and
  // acknowledges the commit with `sizes` (as `body` left them; null: none changed).
  absl::Status WriteTransaction(absl::string_view what, absl::FunctionRef<absl::Status()> body,
                                const LogSizes* sizes = nullptr)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(reader_mu_);
  // Counts a commit and records it with the log sizes it changed in the marks file. Called
  // right after every commit, before anything else commits (write_mu_ held), so that the marks
  // are never ahead of the database.
  void Acknowledge(const LogSizes& sizes) ABSL_EXCLUSIVE_LOCKS_REQUIRED(write_mu_);
  // Deletes the rows of `session`'s log before `start` (its log's start: the rows are nobody's)
  // in transactions of a bounded number of rows, so that group commits go on between them.
  absl::Status DeleteBeforeStart(int64_t session, int64_t start)
      ABSL_LOCKS_EXCLUDED(reader_mu_, write_mu_);
  // Gives the file's free pages back to the file system (PRAGMA incremental_vacuum), in steps of
  // a bounded number of pages, each its own transaction: group commits and reads go on between
  // them, so that a delete or a compaction shrinks the file without one long stall. Pages it
  // fails to give back stay free for later writes and for the next reclaim.
  absl::Status ReclaimFreePages() ABSL_LOCKS_EXCLUDED(reader_mu_, write_mu_);
  // DATA_LOSS when `record`'s log is shorter than the size last acknowledged for it.
  absl::Status CheckAcknowledged(const SessionRecord& record);
  // DATA_LOSS when the checksum of `record`'s checkpoint (none: no checkpoint) is not the one
  // acknowledged last for it, as the marks read at open have it (the commit was lost).
  absl::Status CheckCheckpointAcknowledged(const SessionRecord& record,
                                           std::optional<int64_t> checksum);

  const std::unique_ptr<FileLock> lock_;
  const StoreOptions options_;
  const std::vector<std::string> open_findings_;

  // Writer thread state. The writer connection is used by the writer thread only.
  std::unique_ptr<sqlite::Connection> writer_;
  absl::Mutex queue_mu_;
  absl::CondVar work_cv_;     // the writer waits here: an append, a Flush, the destructor
  absl::CondVar flushed_cv_;  // Flush waits here: a group finished
  std::deque<PendingAppend> queue_ ABSL_GUARDED_BY(queue_mu_);
  size_t queued_rows_ ABSL_GUARDED_BY(queue_mu_) = 0;
  uint64_t next_ticket_ ABSL_GUARDED_BY(queue_mu_) = 1;      // appends are numbered 1, 2, ...
  uint64_t finished_ticket_ ABSL_GUARDED_BY(queue_mu_) = 0;  // every ticket <= it is done
  std::vector<FlushWaiter*> flush_waiters_ ABSL_GUARDED_BY(queue_mu_);
  bool stopping_ ABSL_GUARDED_BY(queue_mu_) = false;
  // The first failed append of each session that has one: its later appends are refused (see
  // Append). Cleared when the session is deleted or replaced.
  absl::flat_hash_map<int64_t, absl::Status> failed_ ABSL_GUARDED_BY(queue_mu_);
  std::thread writer_thread_;
  std::atomic<int64_t> next_staging_{0};  // BeginStaging's last id

  // The read connection, which also runs every write transaction other than a group commit.
  absl::Mutex reader_mu_ ABSL_ACQUIRED_BEFORE(write_mu_);
  std::unique_ptr<sqlite::Connection> reader_ ABSL_GUARDED_BY(reader_mu_);
  absl::BitGen ids_ ABSL_GUARDED_BY(reader_mu_);  // session ids (InsertSession)
  // Held for every write transaction of either connection, so that they queue here instead of
  // polling SQLite's busy handler (busy_timeout remains for other processes).
  absl::Mutex write_mu_ ABSL_ACQUIRED_BEFORE(marks_mu_);
  int64_t generation_ ABSL_GUARDED_BY(write_mu_);  // the database's (schema.h)
  // The checkpoints the open write transaction writes (a checksum) or accepts as they are
  // (none), for Acknowledge to record in the marks.
  std::vector<std::pair<int64_t, std::optional<int64_t>>> checkpoint_marks_
      ABSL_GUARDED_BY(write_mu_);
  absl::Mutex marks_mu_;
  LogMarks marks_ ABSL_GUARDED_BY(marks_mu_);
  // The acknowledged log sizes read at open of the sessions no commit has changed since: what
  // CheckAcknowledged holds a log to. The live marks are not, since a read transaction may
  // predate a commit they already count.
  absl::flat_hash_map<int64_t, int64_t> unconfirmed_ ABSL_GUARDED_BY(marks_mu_);
  // Likewise the checkpoint checksums read at open (LogMarks::GetCheckpoint), of a database
  // behind the marks' generation only (it lost commits): otherwise a mark that differs is behind
  // the database (the process died between a commit and the marks' rewrite), not ahead of it.
  absl::flat_hash_map<int64_t, int64_t> unconfirmed_checkpoints_ ABSL_GUARDED_BY(marks_mu_);
};

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_STORE_STORE_H_
