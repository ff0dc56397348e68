#include "server/store/store.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/random/bit_gen_ref.h"
#include "absl/random/distributions.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "server/store/double_blob.h"
#include "server/store/row_checksum.h"
#include "server/store/schema.h"
#include "server/store/sqlite.h"

namespace dynamem::server {
namespace {

using sqlite::Connection;
using sqlite::Statement;

// How long a connection waits for another process's lock (within the process, write_mu_ orders
// the writers) before its statement fails with UNAVAILABLE.
constexpr int kBusyTimeoutMs = 30000;

constexpr char kSessionColumns[] =
    "id, name, options, created_unix_micros, log_size, coalesce(request_id, '')";
constexpr char kSnapshotColumns[] =
    "id, name, session_name, options, agent_state, log_size, created_unix_micros, "
    "coalesce(request_id, '')";
// ListSnapshots leaves the (possibly large) agent state out.
constexpr char kSnapshotColumnsNoAgent[] =
    "id, name, session_name, options, x'', log_size, created_unix_micros, "
    "coalesce(request_id, '')";
// The checksum last: copies between the two logs (INSERT ... SELECT) carry it along.
constexpr char kLogColumns[] = "idx, state, action, reward, next_state, terminal, checksum";

const std::string& SelectSessionSql() {
  static const std::string* sql =
      new std::string(absl::StrCat("SELECT ", kSessionColumns, " FROM sessions WHERE id = ?"));
  return *sql;
}

int64_t NowMicros() { return absl::ToUnixMicros(absl::Now()); }

absl::Status Annotate(const absl::Status& status, absl::string_view context) {
  return absl::Status(status.code(), absl::StrCat(context, ": ", status.message()));
}

absl::Status NoSession(int64_t id) {
  return absl::NotFoundError(absl::StrCat("session ", id, " not found"));
}

// INVALID_ARGUMENT naming the first row with a NaN reward, which SQLite would store as NULL
// (refused by the schema); OK when there is none.
absl::Status CheckRewards(const std::vector<Transition>& rows, absl::string_view context) {
  const auto nan = std::find_if(rows.begin(), rows.end(),
                                [](const Transition& t) { return std::isnan(t.reward); });
  if (nan == rows.end()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(context, "row ", nan - rows.begin(), " has a NaN reward"));
}

// An append refused because an earlier append of its session failed with `first`.
absl::Status RefusedAfter(int64_t session, const absl::Status& first) {
  return absl::FailedPreconditionError(
      absl::StrCat("appending to session ", session, ": an earlier append of the session failed (",
                   first.message(), "); nothing more of it is stored until it is reloaded"));
}

absl::Status NoSnapshot(absl::string_view name) {
  return absl::NotFoundError(absl::StrCat("snapshot \"", name, "\" not found"));
}

// Runs a statement of `connection` that returns no rows, after `bind` has bound its parameters.
template <typename Bind>
absl::Status Run(Connection& connection, absl::string_view sql, absl::string_view what, Bind bind) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare(sql);
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  bind(statement);
  return statement.Run(what);
}

SessionRecord SessionFromRow(const Statement& row) {
  return SessionRecord{row.ColumnInt64(0), row.ColumnString(1), row.ColumnString(2),
                       row.ColumnInt64(3), row.ColumnInt64(4),  row.ColumnString(5)};
}

SnapshotRecord SnapshotFromRow(const Statement& row) {
  return SnapshotRecord{row.ColumnInt64(0),  row.ColumnString(1), row.ColumnString(2),
                        row.ColumnString(3), row.ColumnString(4), row.ColumnInt64(5),
                        row.ColumnInt64(6),  row.ColumnString(7)};
}

absl::StatusOr<SessionRecord> LoadSession(Connection& connection, int64_t id) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare(SelectSessionSql());
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  statement.BindInt64(1, id);
  absl::StatusOr<bool> row = statement.Step("reading a session");
  if (!row.ok()) return row.status();
  if (!*row) return NoSession(id);
  return SessionFromRow(statement);
}

absl::StatusOr<SnapshotRecord> LoadSnapshot(Connection& connection, absl::string_view name,
                                            bool with_agent_state) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare(
      absl::StrCat("SELECT ", with_agent_state ? kSnapshotColumns : kSnapshotColumnsNoAgent,
                   " FROM snapshots WHERE name = ?"));
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  statement.BindText(1, name);
  absl::StatusOr<bool> row = statement.Step("reading a snapshot");
  if (!row.ok()) return row.status();
  if (!*row) return NoSnapshot(name);
  return SnapshotFromRow(statement);
}

// Inserts a session row (ALREADY_EXISTS on a taken name) and returns it.
// Inserts a session under a random id (63 bits, drawn from `ids`), so that the ids of a fleet's
// daemons do not collide and an id is not used again after its session is deleted (short of a
// chance of 2^-63 per draw).
absl::StatusOr<SessionRecord> InsertSession(Connection& connection, absl::BitGenRef ids,
                                            absl::string_view name, absl::string_view options,
                                            int64_t log_size, absl::string_view request_id) {
  {
    absl::StatusOr<sqlite3_stmt*> stmt =
        connection.Prepare("SELECT id FROM sessions WHERE name = ?");
    if (!stmt.ok()) return stmt.status();
    Statement statement(*stmt);
    statement.BindText(1, name);
    absl::StatusOr<bool> row = statement.Step("looking a session name up");
    if (!row.ok()) return row.status();
    if (*row) {
      return absl::AlreadyExistsError(absl::StrCat("session \"", name, "\" already exists (id ",
                                                   statement.ColumnInt64(0), ")"));
    }
  }
  SessionRecord record{0,           std::string(name), std::string(options),
                       NowMicros(), log_size,          std::string(request_id)};
  absl::StatusOr<sqlite3_stmt*> taken = connection.Prepare("SELECT 1 FROM sessions WHERE id = ?");
  if (!taken.ok()) return taken.status();
  for (bool used = true; used;) {
    record.id = absl::Uniform<int64_t>(ids, 1, std::numeric_limits<int64_t>::max());
    Statement statement(*taken);
    statement.BindInt64(1, record.id);
    absl::StatusOr<bool> row = statement.Step("looking a session id up");
    if (!row.ok()) return row.status();
    used = *row;
  }
  absl::Status status = Run(connection,
                            "INSERT INTO sessions (id, name, options, created_unix_micros, "
                            "log_size, request_id) VALUES (?, ?, ?, ?, ?, NULLIF(?, ''))",
                            "inserting a session", [&](Statement& s) {
                              s.BindInt64(1, record.id);
                              s.BindText(2, record.name);
                              s.BindBlob(3, record.options);
                              s.BindInt64(4, record.created_unix_micros);
                              s.BindInt64(5, record.log_size);
                              s.BindText(6, record.request_id);
                            });
  if (!status.ok()) return status;
  return record;
}

// Deletes the session's log, watermarks and checkpoint (not its row).
absl::Status DeleteSessionContent(Connection& connection, int64_t id) {
  for (const char* sql :
       {"DELETE FROM transitions WHERE session = ?", "DELETE FROM watermarks WHERE session = ?",
        "DELETE FROM checkpoints WHERE session = ?"}) {
    absl::Status status = Run(connection, sql, absl::StrCat("deleting the content of session ", id),
                              [&](Statement& s) { s.BindInt64(1, id); });
    if (!status.ok()) return status;
  }
  return absl::OkStatus();
}

// Copies the snapshot's log into the (empty) log of `session`, and its agent bytes into the
// session's checkpoint.
absl::Status RestoreContent(Connection& connection, const SnapshotRecord& snapshot,
                            int64_t session) {
  absl::Status status =
      Run(connection,
          absl::StrCat("INSERT INTO transitions (session, ", kLogColumns, ") SELECT ?, ",
                       kLogColumns, " FROM snapshot_transitions WHERE snapshot = ?"),
          "copying the snapshot's log", [&](Statement& s) {
            s.BindInt64(1, session);
            s.BindInt64(2, snapshot.id);
          });
  if (!status.ok()) return status;
  status = Run(connection,
               "INSERT INTO watermarks (session, client_id, seq) SELECT ?, client_id, seq FROM "
               "snapshot_watermarks WHERE snapshot = ?",
               "copying the snapshot's watermarks", [&](Statement& s) {
                 s.BindInt64(1, session);
                 s.BindInt64(2, snapshot.id);
               });
  if (!status.ok()) return status;
  return Run(connection,
             "INSERT OR REPLACE INTO checkpoints (session, agent_state, log_size, "
             "created_unix_micros) SELECT ?, agent_state, log_size, ? FROM snapshots WHERE id = ?",
             "copying the snapshot's agent state", [&](Statement& s) {
               s.BindInt64(1, session);
               s.BindInt64(2, NowMicros());
               s.BindInt64(3, snapshot.id);
             });
}

// Writes (or replaces) the checkpoint row of `session`.
absl::Status WriteCheckpoint(Connection& connection, int64_t session,
                             const CheckpointRecord& checkpoint) {
  return Run(connection,
             "INSERT OR REPLACE INTO checkpoints (session, agent_state, log_size, "
             "created_unix_micros, steps, episodes, ingested) VALUES (?, ?, ?, ?, ?, ?, ?)",
             "writing a checkpoint", [&](Statement& s) {
               s.BindInt64(1, session);
               s.BindBlob(2, checkpoint.agent_state);
               s.BindInt64(3, checkpoint.log_size);
               s.BindInt64(4, checkpoint.created_unix_micros != 0 ? checkpoint.created_unix_micros
                                                                  : NowMicros());
               s.BindInt64(5, checkpoint.steps);
               s.BindInt64(6, checkpoint.episodes);
               s.BindInt64(7, checkpoint.ingested);
             });
}

// Inserts `watermarks` as the rows of `table` whose owner is `owner`.
absl::Status WriteWatermarks(Connection& connection, absl::string_view table,
                             absl::string_view owner_column, int64_t owner,
                             const ClientWatermarks& watermarks) {
  for (const std::pair<std::string, int64_t>& mark : watermarks) {
    absl::Status status = Run(connection,
                              absl::StrCat("INSERT INTO ", table, " (", owner_column,
                                           ", client_id, seq) VALUES (?, ?, ?)"),
                              "writing watermarks", [&](Statement& s) {
                                s.BindInt64(1, owner);
                                s.BindText(2, mark.first);
                                s.BindInt64(3, mark.second);
                              });
    if (!status.ok()) return status;
  }
  return absl::OkStatus();
}

// Binds and inserts one transition with `insert` (owner, idx, then the kLogColumns).
absl::Status InsertTransition(sqlite3_stmt* insert, int64_t owner, int64_t idx,
                              const Transition& t) {
  const DoubleBlob state(t.state), next_state(t.next_state);
  Statement statement(insert);
  statement.BindInt64(1, owner);
  statement.BindInt64(2, idx);
  statement.BindBlob(3, state.data(), state.size());
  statement.BindInt64(4, t.action);
  statement.BindDouble(5, t.reward);
  statement.BindBlob(6, next_state.data(), next_state.size());
  statement.BindInt64(7, t.terminal ? 1 : 0);
  statement.BindInt64(
      8,
      RowChecksum(idx, absl::string_view(static_cast<const char*>(state.data()), state.size()),
                  t.action, t.reward,
                  absl::string_view(static_cast<const char*>(next_state.data()), next_state.size()),
                  t.terminal));
  return statement.Run("inserting a transition");
}

// Reads rows of kLogColumns from `statement`, which must select indices [first, end) in order,
// into fn. `owner` names the log in errors ("session 3").
absl::Status ReadTransitions(Statement& statement, absl::string_view owner, int64_t first,
                             int64_t end,
                             const std::function<absl::Status(int64_t, const Transition&)>& fn) {
  const std::string what = absl::StrCat("reading the log of ", owner);
  Transition t;
  int64_t expected = first;
  for (;; ++expected) {
    absl::StatusOr<bool> row = statement.Step(what);
    if (!row.ok()) return row.status();
    if (!*row) break;
    const int64_t idx = statement.ColumnInt64(0);
    if (idx != expected) {
      return absl::DataLossError(
          absl::StrCat(owner, ": log index ", expected, " is missing (the next one is ", idx, ")"));
    }
    auto decode = [&](int column, const char* name, std::vector<double>* out) {
      const absl::string_view bytes = statement.ColumnBytes(column);
      if (DecodeDoubles(bytes, out)) return absl::OkStatus();
      return absl::DataLossError(absl::StrCat(owner, ", log index ", idx, ": the ", name,
                                              " blob has ", bytes.size(),
                                              " bytes, not a multiple of 8"));
    };
    if (absl::Status s = decode(1, "state", &t.state); !s.ok()) return s;
    if (absl::Status s = decode(4, "next_state", &t.next_state); !s.ok()) return s;
    const int64_t action = statement.ColumnInt64(2);
    const double reward = statement.ColumnDouble(3);
    const int64_t terminal = statement.ColumnInt64(5);
    if (statement.ColumnType(6) != SQLITE_INTEGER ||
        statement.ColumnInt64(6) != RowChecksum(idx, statement.ColumnBytes(1), action, reward,
                                                statement.ColumnBytes(4), terminal != 0) ||
        (terminal != 0 && terminal != 1) || action != static_cast<int32_t>(action)) {
      return absl::DataLossError(absl::StrCat(owner, ", log index ", idx,
                                              ": the row does not match its checksum (damaged)"));
    }
    t.action = static_cast<int32_t>(action);
    t.reward = reward;
    t.terminal = terminal != 0;
    absl::Status status = fn(idx, t);
    if (!status.ok()) return status;
  }
  if (expected < end) {
    return absl::DataLossError(
        absl::StrCat(owner, ": the log ends at index ", expected, ", its recorded size is ", end));
  }
  return absl::OkStatus();
}

absl::Status Configure(Connection& connection, Durability durability) {
  return connection.Exec(
      durability == Durability::kFull ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL",
      absl::StrCat("configuring ", connection.path()));
}

}  // namespace

struct Store::FlushWaiter {
  uint64_t target;  // done once every ticket <= target is finished
  absl::Status status;
  bool done = false;
};

absl::Status StoreOptions::Validate() const {
  if (path.empty()) return absl::InvalidArgumentError("StoreOptions.path must not be empty");
  if (path == ":memory:") {
    return absl::InvalidArgumentError(
        "StoreOptions.path must name a file, not \":memory:\" (the store opens it twice)");
  }
  if (commit_delay < absl::ZeroDuration() || commit_delay == absl::InfiniteDuration()) {
    return absl::InvalidArgumentError(
        absl::StrCat("StoreOptions.commit_delay must be finite and >= 0, got ",
                     absl::FormatDuration(commit_delay)));
  }
  if (max_group_rows < 1) {
    return absl::InvalidArgumentError("StoreOptions.max_group_rows must be >= 1, got 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Store>> Store::Open(const StoreOptions& options) {
  absl::Status status = options.Validate();
  if (!status.ok()) return status;
  absl::StatusOr<std::unique_ptr<Connection>> writer =
      Connection::Open(options.path, kBusyTimeoutMs);
  if (!writer.ok()) return writer.status();
  status = CheckAndMigrate(**writer);
  if (!status.ok()) return status;
  status = Configure(**writer, options.durability);
  if (!status.ok()) return status;
  absl::StatusOr<std::unique_ptr<Connection>> reader =
      Connection::Open(options.path, kBusyTimeoutMs);
  if (!reader.ok()) return reader.status();
  status = Configure(**reader, options.durability);
  if (!status.ok()) return status;
  return std::unique_ptr<Store>(new Store(options, std::move(*writer), std::move(*reader)));
}

Store::Store(const StoreOptions& options, std::unique_ptr<Connection> writer,
             std::unique_ptr<Connection> reader)
    : options_(options), writer_(std::move(writer)), reader_(std::move(reader)) {
  writer_thread_ = std::thread(&Store::WriterLoop, this);
}

Store::~Store() {
  {
    absl::MutexLock lock(&queue_mu_);
    stopping_ = true;
    work_cv_.Signal();
  }
  writer_thread_.join();
}

// ---- Group commit ----

void Store::Append(int64_t session, std::string client_id, int64_t client_seq,
                   std::vector<Transition> rows, std::function<void(absl::Status)> done) {
  const absl::Time now = absl::Now();
  absl::MutexLock lock(&queue_mu_);
  assert(!stopping_ && "Append during ~Store");
  // The writer needs waking only to open a group or to close a full one: while it holds a group
  // open it wakes at the deadline anyway, and a wake-up per append (a Control step each) costs
  // a context switch for nothing.
  const bool opens_group = queue_.empty();
  queued_rows_ += rows.size();
  queue_.push_back(PendingAppend{session, std::move(client_id), client_seq, std::move(rows),
                                 std::move(done), next_ticket_++, now});
  if (opens_group || queued_rows_ >= options_.max_group_rows) work_cv_.Signal();
}

absl::Status Store::Flush() {
  absl::MutexLock lock(&queue_mu_);
  FlushWaiter waiter;
  waiter.target = next_ticket_ - 1;
  if (finished_ticket_ >= waiter.target) return absl::OkStatus();
  flush_waiters_.push_back(&waiter);
  work_cv_.Signal();
  while (!waiter.done) flushed_cv_.Wait(&queue_mu_);
  return waiter.status;
}

void Store::DrainAppends() { Flush().IgnoreError(); }

void Store::WriterLoop() {
  for (;;) {
    std::deque<PendingAppend> group;
    std::vector<absl::Status> refused;  // per append of the group
    {
      absl::MutexLock lock(&queue_mu_);
      while (queue_.empty() && !stopping_) work_cv_.Wait(&queue_mu_);
      if (queue_.empty()) return;  // stopping, and everything is committed
      // Hold the group open for more appends, unless someone waits for it or it is full.
      const absl::Time deadline = queue_.front().queued + options_.commit_delay;
      while (!stopping_ && flush_waiters_.empty() && queued_rows_ < options_.max_group_rows &&
             absl::Now() < deadline) {
        work_cv_.WaitWithDeadline(&queue_mu_, deadline);
      }
      size_t rows = 0;
      while (!queue_.empty() &&
             (group.empty() || rows + queue_.front().rows.size() <= options_.max_group_rows)) {
        rows += queue_.front().rows.size();
        group.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      queued_rows_ -= rows;
      for (const PendingAppend& append : group) {
        const auto failed = failed_.find(append.session);
        refused.push_back(failed == failed_.end() ? absl::OkStatus()
                                                  : RefusedAfter(append.session, failed->second));
      }
    }

    const std::vector<absl::Status> statuses = CommitGroup(group, refused);
    {
      // Before the callbacks: an append they make must find its session refused already.
      absl::MutexLock lock(&queue_mu_);
      for (size_t i = 0; i < group.size(); ++i) {
        if (!statuses[i].ok()) failed_.try_emplace(group[i].session, statuses[i]);
      }
    }
    for (size_t i = 0; i < group.size(); ++i) {
      if (group[i].done) group[i].done(statuses[i]);
    }

    absl::MutexLock lock(&queue_mu_);
    finished_ticket_ = group.back().ticket;
    for (size_t w = 0; w < flush_waiters_.size();) {
      FlushWaiter* waiter = flush_waiters_[w];
      for (size_t i = 0; i < group.size() && waiter->status.ok(); ++i) {
        if (group[i].ticket <= waiter->target) waiter->status = statuses[i];
      }
      if (waiter->target <= finished_ticket_) {
        waiter->done = true;
        flush_waiters_[w] = flush_waiters_.back();
        flush_waiters_.pop_back();
      } else {
        ++w;
      }
    }
    flushed_cv_.SignalAll();
  }
}

std::vector<absl::Status> Store::CommitGroup(const std::deque<PendingAppend>& group,
                                             const std::vector<absl::Status>& refused) {
  std::vector<absl::Status> statuses = refused;
  size_t rows = 0;
  for (const PendingAppend& append : group) rows += append.rows.size();

  struct Tail {
    bool exists = false;
    int64_t committed = 0;  // log size before this group
    int64_t size = 0;       // log size with this group's rows
    absl::Status failed;    // an append of the session failed earlier in the group
  };
  absl::flat_hash_map<int64_t, Tail> tails;

  auto body = [&]() -> absl::Status {
    absl::StatusOr<sqlite3_stmt*> select =
        writer_->Prepare("SELECT log_size FROM sessions WHERE id = ?");
    if (!select.ok()) return select.status();
    absl::StatusOr<sqlite3_stmt*> insert = writer_->Prepare(absl::StrCat(
        "INSERT INTO transitions (session, ", kLogColumns, ") VALUES (?, ?, ?, ?, ?, ?, ?, ?)"));
    if (!insert.ok()) return insert.status();
    absl::StatusOr<sqlite3_stmt*> watermark = writer_->Prepare(
        "INSERT INTO watermarks (session, client_id, seq) VALUES (?, ?, ?) "
        "ON CONFLICT (session, client_id) DO UPDATE SET seq = max(seq, excluded.seq)");
    if (!watermark.ok()) return watermark.status();

    for (size_t i = 0; i < group.size(); ++i) {
      const PendingAppend& append = group[i];
      if (!statuses[i].ok()) continue;  // refused
      auto [tail, inserted] = tails.try_emplace(append.session);
      if (inserted) {
        Statement statement(*select);
        statement.BindInt64(1, append.session);
        absl::StatusOr<bool> row = statement.Step("reading a session's log size");
        if (!row.ok()) return row.status();
        tail->second.exists = *row;
        if (*row) tail->second.committed = tail->second.size = statement.ColumnInt64(0);
      }
      if (!tail->second.exists) {
        statuses[i] = Annotate(NoSession(append.session), "appending");
        continue;
      }
      if (!tail->second.failed.ok()) {
        statuses[i] = RefusedAfter(append.session, tail->second.failed);
        continue;
      }
      // Checked here: inserted, a NaN would fail the whole group.
      if (absl::Status s = CheckRewards(
              append.rows, absl::StrCat("appending to session ", append.session, ": "));
          !s.ok()) {
        statuses[i] = s;
        tail->second.failed = std::move(s);
        continue;
      }
      for (const Transition& t : append.rows) {
        absl::Status status = InsertTransition(*insert, append.session, tail->second.size, t);
        if (!status.ok()) {
          return Annotate(
              status, absl::StrCat("session ", append.session, ", log index ", tail->second.size));
        }
        ++tail->second.size;
      }
      if (!append.client_id.empty()) {
        Statement statement(*watermark);
        statement.BindInt64(1, append.session);
        statement.BindText(2, append.client_id);
        statement.BindInt64(3, append.client_seq);
        absl::Status status = statement.Run("raising a watermark");
        if (!status.ok()) return status;
      }
    }
    for (const auto& entry : tails) {
      // Not a structured binding: C++17 lambdas cannot capture one (clang refuses).
      const int64_t session = entry.first;
      const auto& tail = entry.second;
      if (tail.size == tail.committed) continue;
      absl::Status status = Run(*writer_, "UPDATE sessions SET log_size = ? WHERE id = ?",
                                "updating a log size", [&](Statement& s) {
                                  s.BindInt64(1, tail.size);
                                  s.BindInt64(2, session);
                                });
      if (!status.ok()) return status;
    }
    return absl::OkStatus();
  };

  absl::Status status;
  {
    absl::MutexLock write_lock(&write_mu_);
    status = writer_->Transaction(/*write=*/true, "committing", body);
  }
  if (!status.ok()) {
    status = Annotate(status, absl::StrCat("group commit of ", group.size(), " appends (", rows,
                                           " rows) to ", options_.path, " rolled back"));
    for (absl::Status& s : statuses) {
      if (s.ok()) s = status;
    }
  }
  return statuses;
}

// ---- Everything else, on the read connection ----

absl::Status Store::WriteTransaction(absl::string_view what,
                                     absl::FunctionRef<absl::Status()> body) {
  absl::MutexLock write_lock(&write_mu_);
  return reader_->Transaction(/*write=*/true, what, body);
}

absl::StatusOr<SessionRecord> Store::CreateSession(absl::string_view name,
                                                   absl::string_view options,
                                                   absl::string_view request_id) {
  if (name.empty()) return absl::InvalidArgumentError("a session name must not be empty");
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<SessionRecord> record;
  absl::Status status = WriteTransaction(absl::StrCat("creating session \"", name, "\""), [&] {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    record = InsertSession(*reader_, ids_, name, options, /*log_size=*/0, request_id);
    return record.status();
  });
  if (!status.ok()) return status;
  return record;
}

absl::StatusOr<std::vector<SessionRecord>> Store::ListSessions() {
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<sqlite3_stmt*> stmt =
      reader_->Prepare(absl::StrCat("SELECT ", kSessionColumns, " FROM sessions ORDER BY name"));
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  std::vector<SessionRecord> sessions;
  for (;;) {
    absl::StatusOr<bool> row = statement.Step("listing the sessions");
    if (!row.ok()) return row.status();
    if (!*row) break;
    sessions.push_back(SessionFromRow(statement));
  }
  return sessions;
}

absl::StatusOr<SessionRecord> Store::CreateSessionWithLog(absl::string_view name,
                                                          absl::string_view options,
                                                          const std::vector<Transition>& rows,
                                                          const CheckpointRecord& checkpoint,
                                                          const ClientWatermarks& watermarks,
                                                          absl::string_view request_id) {
  if (name.empty()) return absl::InvalidArgumentError("a session name must not be empty");
  const int64_t size = static_cast<int64_t>(rows.size());
  if (checkpoint.log_size < 0 || checkpoint.log_size > size) {
    return absl::OutOfRangeError(absl::StrCat("checkpoint log_size ", checkpoint.log_size,
                                              " is outside [0, ", size, "], the log given"));
  }
  if (absl::Status s = CheckRewards(rows, ""); !s.ok()) return s;
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<SessionRecord> record;
  absl::Status status = WriteTransaction(
      absl::StrCat("creating session \"", name, "\" with its log"), [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        record = InsertSession(*reader_, ids_, name, options, size, request_id);
        if (!record.ok()) return record.status();
        absl::StatusOr<sqlite3_stmt*> insert =
            reader_->Prepare(absl::StrCat("INSERT INTO transitions (session, ", kLogColumns,
                                          ") VALUES (?, ?, ?, ?, ?, ?, ?, ?)"));
        if (!insert.ok()) return insert.status();
        for (int64_t i = 0; i < size; ++i) {
          if (absl::Status s = InsertTransition(*insert, record->id, i, rows[i]); !s.ok()) {
            return s;
          }
        }
        if (absl::Status s =
                WriteWatermarks(*reader_, "watermarks", "session", record->id, watermarks);
            !s.ok()) {
          return s;
        }
        return WriteCheckpoint(*reader_, record->id, checkpoint);
      });
  if (!status.ok()) return status;
  return record;
}

absl::StatusOr<SessionRecord> Store::GetSession(int64_t id) {
  absl::MutexLock lock(&reader_mu_);
  return LoadSession(*reader_, id);
}

absl::Status Store::DeleteSession(int64_t id) {
  DrainAppends();
  absl::MutexLock lock(&reader_mu_);
  const absl::Status status =
      WriteTransaction(absl::StrCat("deleting session ", id), [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> session = LoadSession(*reader_, id);
        if (!session.ok()) return session.status();
        if (absl::Status s = DeleteSessionContent(*reader_, id); !s.ok()) return s;
        return Run(*reader_, "DELETE FROM sessions WHERE id = ?", "deleting a session",
                   [&](Statement& s) { s.BindInt64(1, id); });
      });
  if (status.ok()) AcceptAppends(id);
  return status;
}

absl::StatusOr<ClientWatermarks> Store::Watermarks(int64_t session) {
  absl::MutexLock lock(&reader_mu_);
  ClientWatermarks watermarks;
  absl::Status status = reader_->Transaction(
      /*write=*/false, "reading watermarks", [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
        if (!record.ok()) return record.status();
        absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
            "SELECT client_id, seq FROM watermarks WHERE session = ? ORDER BY client_id");
        if (!stmt.ok()) return stmt.status();
        Statement statement(*stmt);
        statement.BindInt64(1, session);
        for (;;) {
          absl::StatusOr<bool> row = statement.Step("reading watermarks");
          if (!row.ok()) return row.status();
          if (!*row) return absl::OkStatus();
          watermarks.emplace_back(statement.ColumnString(0), statement.ColumnInt64(1));
        }
      });
  if (!status.ok()) return status;
  return watermarks;
}

absl::Status Store::ReadLog(int64_t session, int64_t first,
                            const std::function<absl::Status(int64_t, const Transition&)>& fn) {
  if (first < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("ReadLog's first index must be >= 0, got ", first));
  }
  absl::MutexLock lock(&reader_mu_);
  return reader_->Transaction(/*write=*/false, "reading a log", [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
    if (!record.ok()) return record.status();
    absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
        absl::StrCat("SELECT ", kLogColumns,
                     " FROM transitions WHERE session = ? AND idx >= ? AND idx < ? ORDER BY idx"));
    if (!stmt.ok()) return stmt.status();
    Statement statement(*stmt);
    statement.BindInt64(1, session);
    statement.BindInt64(2, first);
    statement.BindInt64(3, record->log_size);
    return ReadTransitions(statement, absl::StrCat("session ", session), first, record->log_size,
                           fn);
  });
}

absl::Status Store::PutCheckpoint(int64_t session, const CheckpointRecord& checkpoint) {
  DrainAppends();
  absl::MutexLock lock(&reader_mu_);
  return WriteTransaction(
      absl::StrCat("putting the checkpoint of session ", session), [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
        if (!record.ok()) return record.status();
        if (checkpoint.log_size < 0 || checkpoint.log_size > record->log_size) {
          return absl::OutOfRangeError(absl::StrCat("checkpoint log_size ", checkpoint.log_size,
                                                    " is outside [0, ", record->log_size,
                                                    "], the durable log of session ", session));
        }
        return WriteCheckpoint(*reader_, session, checkpoint);
      });
}

absl::StatusOr<CheckpointRecord> Store::GetCheckpoint(int64_t session) {
  absl::MutexLock lock(&reader_mu_);
  CheckpointRecord checkpoint;
  absl::Status status = reader_->Transaction(
      /*write=*/false, "reading a checkpoint", [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
        if (!record.ok()) return record.status();
        absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
            "SELECT agent_state, log_size, created_unix_micros, steps, episodes, ingested "
            "FROM checkpoints WHERE session = ?");
        if (!stmt.ok()) return stmt.status();
        Statement statement(*stmt);
        statement.BindInt64(1, session);
        absl::StatusOr<bool> row = statement.Step("reading a checkpoint");
        if (!row.ok()) return row.status();
        if (!*row) {
          return absl::NotFoundError(absl::StrCat("session ", session, " has no checkpoint"));
        }
        checkpoint = {statement.ColumnString(0), statement.ColumnInt64(1),
                      statement.ColumnInt64(2),  statement.ColumnInt64(3),
                      statement.ColumnInt64(4),  statement.ColumnInt64(5)};
        return absl::OkStatus();
      });
  if (!status.ok()) return status;
  return checkpoint;
}

// ---- Snapshots ----

absl::StatusOr<SnapshotRecord> Store::CreateSnapshot(absl::string_view name, int64_t session,
                                                     absl::string_view options,
                                                     absl::string_view agent_state,
                                                     int64_t log_size,
                                                     const ClientWatermarks& watermarks,
                                                     absl::string_view request_id) {
  if (name.empty()) return absl::InvalidArgumentError("a snapshot name must not be empty");
  DrainAppends();
  absl::MutexLock lock(&reader_mu_);
  SnapshotRecord snapshot{0,
                          std::string(name),
                          "",
                          std::string(options),
                          std::string(agent_state),
                          log_size,
                          NowMicros(),
                          std::string(request_id)};
  absl::Status status = WriteTransaction(
      absl::StrCat("creating snapshot \"", name, "\" of session ", session), [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
        if (!record.ok()) return record.status();
        if (log_size < 0 || log_size > record->log_size) {
          return absl::OutOfRangeError(absl::StrCat("snapshot log_size ", log_size,
                                                    " is outside [0, ", record->log_size,
                                                    "], the durable log of session ", session));
        }
        absl::StatusOr<SnapshotRecord> existing = LoadSnapshot(*reader_, name, false);
        if (existing.ok()) {
          return absl::AlreadyExistsError(absl::StrCat("snapshot \"", name, "\" already exists"));
        }
        if (existing.status().code() != absl::StatusCode::kNotFound) return existing.status();
        snapshot.session_name = record->name;
        absl::Status inserted =
            Run(*reader_,
                "INSERT INTO snapshots (name, session_name, options, agent_state, log_size, "
                "created_unix_micros, request_id) VALUES (?, ?, ?, ?, ?, ?, NULLIF(?, ''))",
                "inserting a snapshot", [&](Statement& s) {
                  s.BindText(1, snapshot.name);
                  s.BindText(2, snapshot.session_name);
                  s.BindBlob(3, snapshot.options);
                  s.BindBlob(4, snapshot.agent_state);
                  s.BindInt64(5, snapshot.log_size);
                  s.BindInt64(6, snapshot.created_unix_micros);
                  s.BindText(7, snapshot.request_id);
                });
        if (!inserted.ok()) return inserted;
        snapshot.id = sqlite3_last_insert_rowid(reader_->db());
        if (absl::Status s = WriteWatermarks(*reader_, "snapshot_watermarks", "snapshot",
                                             snapshot.id, watermarks);
            !s.ok()) {
          return s;
        }
        return Run(*reader_,
                   absl::StrCat("INSERT INTO snapshot_transitions (snapshot, ", kLogColumns,
                                ") SELECT ?, ", kLogColumns,
                                " FROM transitions WHERE session = ? AND idx < ?"),
                   "copying the log", [&](Statement& s) {
                     s.BindInt64(1, snapshot.id);
                     s.BindInt64(2, session);
                     s.BindInt64(3, log_size);
                   });
      });
  if (!status.ok()) return status;
  return snapshot;
}

absl::StatusOr<std::vector<SnapshotRecord>> Store::ListSnapshots() {
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
      absl::StrCat("SELECT ", kSnapshotColumnsNoAgent, " FROM snapshots ORDER BY name"));
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  std::vector<SnapshotRecord> snapshots;
  for (;;) {
    absl::StatusOr<bool> row = statement.Step("listing the snapshots");
    if (!row.ok()) return row.status();
    if (!*row) break;
    snapshots.push_back(SnapshotFromRow(statement));
  }
  return snapshots;
}

absl::StatusOr<SnapshotRecord> Store::GetSnapshot(absl::string_view name) {
  absl::MutexLock lock(&reader_mu_);
  return LoadSnapshot(*reader_, name, /*with_agent_state=*/true);
}

absl::Status Store::ReadSnapshotLog(
    absl::string_view name, const std::function<absl::Status(int64_t, const Transition&)>& fn) {
  absl::MutexLock lock(&reader_mu_);
  return reader_->Transaction(/*write=*/false, "reading a snapshot's log", [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    absl::StatusOr<SnapshotRecord> snapshot = LoadSnapshot(*reader_, name, false);
    if (!snapshot.ok()) return snapshot.status();
    absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
        absl::StrCat("SELECT ", kLogColumns,
                     " FROM snapshot_transitions WHERE snapshot = ? AND idx < ? ORDER BY idx"));
    if (!stmt.ok()) return stmt.status();
    Statement statement(*stmt);
    statement.BindInt64(1, snapshot->id);
    statement.BindInt64(2, snapshot->log_size);
    return ReadTransitions(statement, absl::StrCat("snapshot \"", name, "\""), 0,
                           snapshot->log_size, fn);
  });
}

absl::Status Store::DeleteSnapshot(absl::string_view name) {
  absl::MutexLock lock(&reader_mu_);
  return WriteTransaction(absl::StrCat("deleting snapshot \"", name, "\""), [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    absl::StatusOr<SnapshotRecord> snapshot = LoadSnapshot(*reader_, name, false);
    if (!snapshot.ok()) return snapshot.status();
    for (const char* sql : {"DELETE FROM snapshot_transitions WHERE snapshot = ?",
                            "DELETE FROM snapshot_watermarks WHERE snapshot = ?",
                            "DELETE FROM snapshots WHERE id = ?"}) {
      absl::Status status = Run(*reader_, sql, "deleting a snapshot",
                                [&](Statement& s) { s.BindInt64(1, snapshot->id); });
      if (!status.ok()) return status;
    }
    return absl::OkStatus();
  });
}

absl::StatusOr<SessionRecord> Store::CreateSessionFromSnapshot(absl::string_view snapshot,
                                                               absl::string_view new_name,
                                                               absl::string_view request_id) {
  if (new_name.empty()) return absl::InvalidArgumentError("a session name must not be empty");
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<SessionRecord> session;
  absl::Status status = WriteTransaction(
      absl::StrCat("restoring snapshot \"", snapshot, "\" into a new session \"", new_name, "\""),
      [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SnapshotRecord> source = LoadSnapshot(*reader_, snapshot, false);
        if (!source.ok()) return source.status();
        session =
            InsertSession(*reader_, ids_, new_name, source->options, source->log_size, request_id);
        if (!session.ok()) return session.status();
        return RestoreContent(*reader_, *source, session->id);
      });
  if (!status.ok()) return status;
  return session;
}

absl::StatusOr<SessionRecord> Store::ReplaceSessionFromSnapshot(absl::string_view snapshot,
                                                                int64_t session,
                                                                absl::string_view request_id) {
  DrainAppends();
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<SessionRecord> record;
  absl::Status status = WriteTransaction(
      absl::StrCat("restoring snapshot \"", snapshot, "\" into session ", session),
      [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SnapshotRecord> source = LoadSnapshot(*reader_, snapshot, false);
        if (!source.ok()) return source.status();
        record = LoadSession(*reader_, session);
        if (!record.ok()) return record.status();
        absl::Status replaced = DeleteSessionContent(*reader_, session);
        if (!replaced.ok()) return replaced;
        replaced = RestoreContent(*reader_, *source, session);
        if (!replaced.ok()) return replaced;
        record->options = source->options;
        record->log_size = source->log_size;
        record->request_id = std::string(request_id);
        return Run(*reader_,
                   "UPDATE sessions SET options = ?, log_size = ?, request_id = NULLIF(?, '') "
                   "WHERE id = ?",
                   "updating the session", [&](Statement& s) {
                     s.BindBlob(1, record->options);
                     s.BindInt64(2, record->log_size);
                     s.BindText(3, record->request_id);
                     s.BindInt64(4, session);
                   });
      });
  if (!status.ok()) return status;
  AcceptAppends(session);
  return record;
}

absl::Status Store::ProbeWrite() {
  absl::MutexLock lock(&reader_mu_);
  return WriteTransaction("probing for a write", [&] {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    // A row put and taken away again in one transaction: its page is written at the commit (an
    // UPDATE to the same values writes nothing). Session 0 and client "" are nobody's.
    absl::Status s =
        Run(*reader_, "INSERT INTO watermarks (session, client_id, seq) VALUES (0, '', 0)",
            "probing for a write", [](Statement&) {});
    if (!s.ok()) return s;
    return Run(*reader_, "DELETE FROM watermarks WHERE session = 0 AND client_id = ''",
               "probing for a write", [](Statement&) {});
  });
}

void Store::AcceptAppends(int64_t session) {
  absl::MutexLock lock(&queue_mu_);
  failed_.erase(session);
}

}  // namespace dynamem::server
