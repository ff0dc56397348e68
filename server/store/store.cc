#include "server/store/store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cassert>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/random/bit_gen_ref.h"
#include "absl/random/distributions.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "server/store/double_blob.h"
#include "server/store/log_marks.h"
#include "server/store/record_checksum.h"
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
// The free pages one step of Store::ReclaimFreePages gives back: 1 MiB of 4 KiB pages, about
// 10 ms of writing, the longest a group commit waits for it (docs/benchmarks.md).
constexpr int kVacuumStepPages = 256;
// The log rows one transaction of a compaction deletes (Store::DeleteBeforeStart): about 10 ms,
// the longest a group commit waits for it (docs/benchmarks.md).
constexpr int64_t kTrimBatchRows = 5000;

// Each record's checksum last (record_checksum.h), read by the Check* functions below.
constexpr char kSessionColumns[] =
    "id, name, options, created_unix_micros, log_size, coalesce(request_id, ''), checksum";
constexpr char kSnapshotColumns[] =
    "id, name, session_name, options, agent_state, log_size, created_unix_micros, "
    "coalesce(request_id, ''), checksum, steps, episodes, ingested";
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

// Whether the integer in `column` of `row` is `checksum`.
bool Matches(const Statement& row, int column, int64_t checksum) {
  return row.ColumnType(column) == SQLITE_INTEGER && row.ColumnInt64(column) == checksum;
}

absl::Status Damaged(absl::string_view what) {
  return absl::DataLossError(absl::StrCat(what, " does not match its checksum (damaged)"));
}

// The session of a row of kSessionColumns, its `damage` set when the row fails its checksum.
SessionRecord SessionFromRow(const Statement& row) {
  SessionRecord r{row.ColumnInt64(0), row.ColumnString(1), row.ColumnString(2), row.ColumnInt64(3),
                  row.ColumnInt64(4), row.ColumnString(5), absl::OkStatus()};
  if (!Matches(row, 6, SessionChecksum(r))) {
    r.damage = Damaged(absl::StrCat("session '", r.name, "' (id ", r.id, "): its sessions row"));
  }
  return r;
}

std::string SessionName(const SessionRecord& r) {
  return absl::StrCat("session '", r.name, "' (id ", r.id, ")");
}

// Only the id and name of a snapshot row (to delete a damaged one or to name it).
SnapshotRecord IdAndName(const Statement& row) {
  SnapshotRecord r;
  r.id = row.ColumnInt64(0);
  r.name = row.ColumnString(1);
  return r;
}

// The snapshot of a row of kSnapshotColumns, its agent_state left empty (it can be large: the
// checksum reads it in place); DATA_LOSS when the row fails its checksum.
absl::StatusOr<SnapshotRecord> SnapshotFromRow(const Statement& row) {
  SnapshotRecord r{row.ColumnInt64(0),
                   row.ColumnString(1),
                   row.ColumnString(2),
                   row.ColumnString(3),
                   "",
                   row.ColumnInt64(5),
                   row.ColumnInt64(6),
                   row.ColumnString(7),
                   {row.ColumnInt64(9), row.ColumnInt64(10), row.ColumnInt64(11)}};
  if (!Matches(row, 8, SnapshotChecksum(r, row.ColumnBytes(4)))) {
    return Damaged(absl::StrCat("snapshot '", r.name, "' (id ", r.id, "): its snapshots row"));
  }
  return r;
}

// The session's row as it is, damaged or not: what deleting or replacing it needs.
absl::StatusOr<SessionRecord> LoadSessionAsIs(Connection& connection, int64_t id) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare(SelectSessionSql());
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  statement.BindInt64(1, id);
  absl::StatusOr<bool> row = statement.Step("reading a session");
  if (!row.ok()) return row.status();
  if (!*row) return NoSession(id);
  return SessionFromRow(statement);
}

// The session; DATA_LOSS when its row fails its checksum.
absl::StatusOr<SessionRecord> LoadSession(Connection& connection, int64_t id) {
  absl::StatusOr<SessionRecord> record = LoadSessionAsIs(connection, id);
  if (record.ok() && !record->damage.ok()) return record->damage;
  return record;
}

// The snapshot with its agent state, read with incremental blob I/O into the record's string
// (one copy: no SQLite value of the whole blob beside it); DATA_LOSS when its row fails its
// checksum, unless `as_is` (to delete it: only its id and name are read).
absl::StatusOr<SnapshotRecord> LoadSnapshot(Connection& connection, absl::string_view name,
                                            bool as_is = false) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare(
      "SELECT id, name, session_name, options, length(agent_state), log_size, "
      "created_unix_micros, coalesce(request_id, ''), checksum, steps, "
      "episodes, ingested FROM snapshots WHERE name = ?");
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  statement.BindText(1, name);
  absl::StatusOr<bool> row = statement.Step("reading a snapshot");
  if (!row.ok()) return row.status();
  if (!*row) return NoSnapshot(name);
  if (as_is) return IdAndName(statement);
  SnapshotRecord r{
      statement.ColumnInt64(0),
      statement.ColumnString(1),
      statement.ColumnString(2),
      statement.ColumnString(3),
      "",
      statement.ColumnInt64(5),
      statement.ColumnInt64(6),
      statement.ColumnString(7),
      {statement.ColumnInt64(9), statement.ColumnInt64(10), statement.ColumnInt64(11)}};
  r.agent_state.reserve(static_cast<size_t>(statement.ColumnInt64(4)));
  if (absl::Status s = connection.ReadBlob(
          "snapshots", "agent_state", r.id,
          [&](absl::string_view chunk) { r.agent_state.append(chunk.data(), chunk.size()); });
      !s.ok()) {
    return s;
  }
  if (!Matches(statement, 8, SnapshotChecksum(r))) {
    return Damaged(absl::StrCat("snapshot '", r.name, "' (id ", r.id, "): its snapshots row"));
  }
  return r;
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
  SessionRecord record{0,        std::string(name),       std::string(options), NowMicros(),
                       log_size, std::string(request_id), absl::OkStatus()};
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
  absl::Status status =
      Run(connection,
          "INSERT INTO sessions (id, name, options, created_unix_micros, "
          "log_size, request_id, checksum) VALUES (?, ?, ?, ?, ?, NULLIF(?, ''), ?)",
          "inserting a session", [&](Statement& s) {
            s.BindInt64(1, record.id);
            s.BindText(2, record.name);
            s.BindBlob(3, record.options);
            s.BindInt64(4, record.created_unix_micros);
            s.BindInt64(5, record.log_size);
            s.BindText(6, record.request_id);
            s.BindInt64(7, SessionChecksum(record));
          });
  if (!status.ok()) return status;
  return record;
}

// Deletes the session's log, watermarks and checkpoint (not its row).
absl::Status DeleteSessionContent(Connection& connection, int64_t id) {
  for (const char* sql :
       {"DELETE FROM transitions WHERE session = ?", "DELETE FROM watermarks WHERE session = ?",
        "DELETE FROM checkpoints WHERE session = ?", "DELETE FROM log_starts WHERE session = ?"}) {
    absl::Status status = Run(connection, sql, absl::StrCat("deleting the content of session ", id),
                              [&](Statement& s) { s.BindInt64(1, id); });
    if (!status.ok()) return status;
  }
  return absl::OkStatus();
}

absl::Status WriteCheckpoint(Connection& connection, int64_t session,
                             const CheckpointRecord& checkpoint, int64_t* checksum);

// Copies the snapshot's log into the (empty) log of `session`, and its agent bytes (moved out of
// `snapshot`) into the session's checkpoint, whose checksum goes to `*checkpoint_checksum`.
absl::Status RestoreContent(Connection& connection, SnapshotRecord& snapshot, int64_t session,
                            int64_t* checkpoint_checksum) {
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
               "INSERT INTO watermarks (session, client_id, seq, checksum) SELECT ?, client_id, "
               "seq, checksum FROM snapshot_watermarks WHERE snapshot = ?",
               "copying the snapshot's watermarks", [&](Statement& s) {
                 s.BindInt64(1, session);
                 s.BindInt64(2, snapshot.id);
               });
  if (!status.ok()) return status;
  status = Run(connection,
               "INSERT INTO log_starts (session, start, prelude, checksum) SELECT ?, start, "
               "prelude, checksum FROM snapshot_log_starts WHERE snapshot = ?",
               "copying the snapshot's log start", [&](Statement& s) {
                 s.BindInt64(1, session);
                 s.BindInt64(2, snapshot.id);
               });
  if (!status.ok()) return status;
  CheckpointRecord checkpoint;
  checkpoint.agent_state = std::move(snapshot.agent_state);
  checkpoint.log_size = snapshot.log_size;
  checkpoint.steps = snapshot.counters.steps;
  checkpoint.episodes = snapshot.counters.episodes;
  checkpoint.ingested = snapshot.counters.ingested;
  return WriteCheckpoint(connection, session, checkpoint, checkpoint_checksum);
}

// Writes (or replaces) the checkpoint row of `session`; its checksum goes to `*checksum`. The
// agent state goes in with incremental blob I/O (Connection::WriteBlob), not copied.
absl::Status WriteCheckpoint(Connection& connection, int64_t session,
                             const CheckpointRecord& checkpoint, int64_t* checksum) {
  const int64_t created =
      checkpoint.created_unix_micros != 0 ? checkpoint.created_unix_micros : NowMicros();
  CheckpointRecord fields;  // the record's own fields but its agent state
  fields.log_size = checkpoint.log_size;
  fields.created_unix_micros = created;
  fields.steps = checkpoint.steps;
  fields.episodes = checkpoint.episodes;
  fields.ingested = checkpoint.ingested;
  *checksum = CheckpointChecksum(session, fields, checkpoint.agent_state);
  absl::Status status = Run(connection,
                            "INSERT OR REPLACE INTO checkpoints (session, agent_state, log_size, "
                            "created_unix_micros, steps, episodes, ingested, checksum) "
                            "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                            "writing a checkpoint", [&](Statement& s) {
                              s.BindInt64(1, session);
                              s.BindZeroBlob(2, checkpoint.agent_state.size());
                              s.BindInt64(3, fields.log_size);
                              s.BindInt64(4, fields.created_unix_micros);
                              s.BindInt64(5, fields.steps);
                              s.BindInt64(6, fields.episodes);
                              s.BindInt64(7, fields.ingested);
                              s.BindInt64(8, *checksum);
                            });
  if (!status.ok()) return status;
  return connection.WriteBlob("checkpoints", "agent_state", session, checkpoint.agent_state);
}

// Inserts `watermarks` as the rows of `table` whose owner is `owner`.
absl::Status WriteWatermarks(Connection& connection, absl::string_view table,
                             absl::string_view owner_column, int64_t owner,
                             const ClientWatermarks& watermarks) {
  for (const std::pair<std::string, int64_t>& mark : watermarks) {
    absl::Status status = Run(connection,
                              absl::StrCat("INSERT INTO ", table, " (", owner_column,
                                           ", client_id, seq, checksum) VALUES (?, ?, ?, ?)"),
                              "writing watermarks", [&](Statement& s) {
                                s.BindInt64(1, owner);
                                s.BindText(2, mark.first);
                                s.BindInt64(3, mark.second);
                                s.BindInt64(4, WatermarkChecksum(mark.first, mark.second));
                              });
    if (!status.ok()) return status;
  }
  return absl::OkStatus();
}

// The fields of a LogStart after its index, as the prelude blob: 8-byte little-endian integers,
// the repeats, the bits of the two rewards, then each repeated index.
std::string EncodePrelude(const LogStart& start) {
  std::vector<int64_t> values = {start.repeats, 0, 0};
  std::memcpy(&values[1], &start.reward_min, 8);
  std::memcpy(&values[2], &start.reward_max, 8);
  values.insert(values.end(), start.repeated.begin(), start.repeated.end());
  std::string bytes(values.size() * 8, '\0');
  for (size_t i = 0; i < values.size(); ++i) {
    for (int b = 0; b < 8; ++b) {
      bytes[8 * i + b] = static_cast<char>(static_cast<uint64_t>(values[i]) >> (8 * b));
    }
  }
  return bytes;
}

bool DecodePrelude(absl::string_view bytes, LogStart* start) {
  if (bytes.size() % 8 != 0 || bytes.size() < 24) return false;
  std::vector<int64_t> values(bytes.size() / 8);
  for (size_t i = 0; i < values.size(); ++i) {
    uint64_t v = 0;
    for (int b = 0; b < 8; ++b)
      v |= uint64_t{static_cast<unsigned char>(bytes[8 * i + b])} << (8 * b);
    values[i] = static_cast<int64_t>(v);
  }
  start->repeats = values[0];
  std::memcpy(&start->reward_min, &values[1], 8);
  std::memcpy(&start->reward_max, &values[2], 8);
  start->repeated.assign(values.begin() + 3, values.end());
  return true;
}

// The start of the log of `owner` (table log_starts or snapshot_log_starts, keyed by
// `owner_column`): index 0 and nothing else when it has no row; DATA_LOSS naming `what` when
// its row fails its checksum.
absl::StatusOr<LogStart> ReadStart(Connection& connection, absl::string_view table,
                                   absl::string_view owner_column, int64_t owner,
                                   absl::string_view what) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare(absl::StrCat(
      "SELECT start, prelude, checksum FROM ", table, " WHERE ", owner_column, " = ?"));
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  statement.BindInt64(1, owner);
  absl::StatusOr<bool> row = statement.Step("reading a log start");
  if (!row.ok()) return row.status();
  LogStart start;
  if (!*row) return start;
  start.index = statement.ColumnInt64(0);
  if (!Matches(statement, 2, LogStartChecksum(start.index, statement.ColumnBytes(1))) ||
      !DecodePrelude(statement.ColumnBytes(1), &start) || start.index < 0) {
    return Damaged(absl::StrCat(what, ": its ", table, " row"));
  }
  return start;
}

// Writes (or replaces) the start of the log of `owner` in `table`.
absl::Status WriteStart(Connection& connection, absl::string_view table,
                        absl::string_view owner_column, int64_t owner, const LogStart& start) {
  const std::string prelude = EncodePrelude(start);
  return Run(connection,
             absl::StrCat("INSERT OR REPLACE INTO ", table, " (", owner_column,
                          ", start, prelude, checksum) VALUES (?, ?, ?, ?)"),
             "writing a log start", [&](Statement& s) {
               s.BindInt64(1, owner);
               s.BindInt64(2, start.index);
               s.BindBlob(3, prelude);
               s.BindInt64(4, LogStartChecksum(start.index, prelude));
             });
}

// Compaction (Store::PutCheckpoint): records `trim` as the log's start of `record`; the rows
// before it are nobody's from the commit on, and Store::DeleteBeforeStart deletes them after it.
// OUT_OF_RANGE unless trim.index is within [the current start, `covered`]; INVALID_ARGUMENT
// unless trim.repeated ascends from trim.index on.
absl::Status TrimLog(Connection& connection, const SessionRecord& record, int64_t covered,
                     const LogStart& trim) {
  absl::StatusOr<LogStart> current =
      ReadStart(connection, "log_starts", "session", record.id, SessionName(record));
  if (!current.ok()) return current.status();
  if (trim.index < current->index || trim.index > covered) {
    return absl::OutOfRangeError(absl::StrCat("log start ", trim.index, " is outside [",
                                              current->index, ", ", covered, "] for ",
                                              SessionName(record)));
  }
  if (!std::is_sorted(trim.repeated.begin(), trim.repeated.end()) ||
      (!trim.repeated.empty() && trim.repeated.front() < trim.index)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the repeated indices of log start ", trim.index, " must ascend from it on"));
  }
  return WriteStart(connection, "log_starts", "session", record.id, trim);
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
  const int64_t terminal = TerminalCode(t.termination());
  statement.BindInt64(7, terminal);
  statement.BindInt64(
      8,
      RowChecksum(idx, absl::string_view(static_cast<const char*>(state.data()), state.size()),
                  t.action, t.reward,
                  absl::string_view(static_cast<const char*>(next_state.data()), next_state.size()),
                  terminal));
  return statement.Run("inserting a transition");
}

// The transition of the current row of kLogColumns in `statement`; DATA_LOSS naming `owner` and
// the index when the row fails its checksum.
absl::Status DecodeRow(const Statement& statement, absl::string_view owner, Transition* t) {
  const int64_t idx = statement.ColumnInt64(0);
  auto decode = [&](int column, const char* name, std::vector<double>* out) {
    const absl::string_view bytes = statement.ColumnBytes(column);
    if (DecodeDoubles(bytes, out)) return absl::OkStatus();
    return absl::DataLossError(absl::StrCat(owner, ", log index ", idx, ": the ", name,
                                            " blob has ", bytes.size(),
                                            " bytes, not a multiple of 8"));
  };
  if (absl::Status s = decode(1, "state", &t->state); !s.ok()) return s;
  if (absl::Status s = decode(4, "next_state", &t->next_state); !s.ok()) return s;
  const int64_t action = statement.ColumnInt64(2);
  const double reward = statement.ColumnDouble(3);
  const int64_t terminal = statement.ColumnInt64(5);
  if (!Matches(statement, 6,
               RowChecksum(idx, statement.ColumnBytes(1), action, reward, statement.ColumnBytes(4),
                           terminal)) ||
      terminal < 0 || terminal > 3 || action != static_cast<int32_t>(action)) {
    return absl::DataLossError(absl::StrCat(owner, ", log index ", idx,
                                            ": the row does not match its checksum (damaged)"));
  }
  t->action = static_cast<int32_t>(action);
  t->reward = reward;
  t->terminal = terminal != 0;
  t->ending = terminal >= 2 ? static_cast<Ending>(terminal - 1) : Ending::kUnsaid;
  return absl::OkStatus();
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
    if (absl::Status s = DecodeRow(statement, owner, &t); !s.ok()) return s;
    absl::Status status = fn(idx, t);
    if (!status.ok()) return status;
  }
  if (expected < end) {
    return absl::DataLossError(
        absl::StrCat(owner, ": the log ends at index ", expected, ", its recorded size is ", end));
  }
  return absl::OkStatus();
}

// Sets the database's generation (schema.h) in the open write transaction.
absl::Status WriteGeneration(Connection& connection, int64_t generation) {
  return Run(connection, "UPDATE generation SET value = ?", "counting the commit",
             [&](Statement& s) { s.BindInt64(1, generation); });
}

// What PRAGMA quick_check finds, one line each; none for a sound file.
absl::StatusOr<std::vector<std::string>> QuickCheck(Connection& connection) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare("PRAGMA quick_check");
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  std::vector<std::string> findings;
  for (;;) {
    absl::StatusOr<bool> row = statement.Step("running PRAGMA quick_check");
    if (!row.ok()) {
      // A file SQLite cannot read far enough to check is a finding too.
      if (absl::IsDataLoss(row.status())) {
        findings.push_back(absl::StrCat("quick_check: ", row.status().message()));
        return findings;
      }
      return row.status();
    }
    if (!*row) return findings;
    std::string line = statement.ColumnString(0);
    if (line != "ok") findings.push_back(absl::StrCat("quick_check: ", line));
  }
}

absl::Status Configure(Connection& connection, Durability durability) {
  return connection.Exec(
      durability == Durability::kFull ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL",
      absl::StrCat("configuring ", connection.path()));
}

// The folder of `path` must be the daemon's own: a folder that another user owns, or that
// anyone may write to, lets them replace the database or its WAL under the daemon.
absl::Status CheckFolder(const std::string& path) {
  std::string folder = std::filesystem::path(path).parent_path().string();
  if (folder.empty()) folder = ".";
  struct stat st;
  if (stat(folder.c_str(), &st) != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot open ", path, ": its folder: ", std::strerror(errno)));
  }
  if (st.st_uid != geteuid()) {
    return absl::FailedPreconditionError(absl::StrCat("refusing ", path, ": its folder ", folder,
                                                      " belongs to uid ", st.st_uid,
                                                      ", not to this process's uid ", geteuid()));
  }
  if ((st.st_mode & S_IWOTH) != 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "refusing ", path, ": anyone may write to its folder ", folder, " (chmod o-w)"));
  }
  return absl::OkStatus();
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
  if (max_queued_rows < max_group_rows) {
    return absl::InvalidArgumentError(
        absl::StrCat("StoreOptions.max_queued_rows must be >= max_group_rows (", max_group_rows,
                     "), got ", max_queued_rows));
  }
  return absl::OkStatus();
}

Store::FileLock::~FileLock() { close(fd); }

absl::StatusOr<std::unique_ptr<Store>> Store::Open(const StoreOptions& options) {
  absl::Status status = options.Validate();
  if (!status.ok()) return status;
  if (status = CheckFolder(options.path); !status.ok()) return status;
  // Created here, 0600 whatever the umask, so that SQLite (which copies the database's mode to
  // its WAL and shared-memory files) never makes a file others may read.
  const int fd = open(options.path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot open ", options.path, ": ", std::strerror(errno)));
  }
  auto lock = std::make_unique<FileLock>(fd);
  if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
    if (errno == EWOULDBLOCK) {
      return absl::FailedPreconditionError(
          absl::StrCat("another dynamemd has ", options.path,
                       " open (it holds the file's exclusive lock): refusing to write beside it"));
    }
    return absl::FailedPreconditionError(
        absl::StrCat("cannot lock ", options.path, ": ", std::strerror(errno)));
  }
  absl::StatusOr<std::unique_ptr<Connection>> writer =
      Connection::Open(options.path, kBusyTimeoutMs);
  if (!writer.ok()) return writer.status();
  status = CheckAndMigrate(**writer);
  if (!status.ok()) return status;
  status = Configure(**writer, options.durability);
  if (!status.ok()) return status;
  // What an import that died with its process staged (Store::Stage) belongs to no session.
  status = (*writer)->Exec("DELETE FROM import_staging", "dropping the rows of unfinished imports");
  if (!status.ok()) return status;
  absl::StatusOr<std::unique_ptr<Connection>> reader =
      Connection::Open(options.path, kBusyTimeoutMs);
  if (!reader.ok()) return reader.status();
  status = Configure(**reader, options.durability);
  if (!status.ok()) return status;
  std::vector<std::string> findings;
  absl::StatusOr<std::vector<std::string>> quick = QuickCheck(**reader);
  if (!quick.ok()) return quick.status();
  findings = *std::move(quick);
  absl::StatusOr<LogMarks> marks = LogMarks::Load(options.path);
  if (!marks.ok()) {
    findings.push_back(std::string(marks.status().message()));
    marks = LogMarks::Empty(options.path);
  }
  absl::StatusOr<int64_t> generation =
      (*reader)->QueryInt("SELECT value FROM generation", "reading the generation");
  if (!generation.ok()) {
    // A damaged page: the count is unknown, and is taken from the marks.
    findings.push_back(std::string(generation.status().message()));
    generation = marks->generation();
  } else if (*generation < marks->generation()) {
    findings.push_back(absl::StrCat(
        "the database has ", *generation, " commits, ", marks->generation(), " were acknowledged (",
        marks->path(),
        "): it lost committed writes (a damaged or missing WAL); sessions whose logs lost rows "
        "are quarantined, the others are served as of the last commit kept"));
  }
  return std::unique_ptr<Store>(new Store(options, std::move(lock), std::move(*writer),
                                          std::move(*reader), *std::move(marks), *generation,
                                          std::move(findings)));
}

Store::Store(const StoreOptions& options, std::unique_ptr<FileLock> lock,
             std::unique_ptr<Connection> writer, std::unique_ptr<Connection> reader, LogMarks marks,
             int64_t generation, std::vector<std::string> findings)
    : lock_(std::move(lock)),
      options_(options),
      open_findings_(std::move(findings)),
      writer_(std::move(writer)),
      reader_(std::move(reader)),
      generation_(generation),
      marks_(std::move(marks)),
      unconfirmed_(marks_.sizes().begin(), marks_.sizes().end()),
      unconfirmed_checkpoints_(generation < marks_.generation()
                                   ? absl::flat_hash_map<int64_t, int64_t>(
                                         marks_.checkpoints().begin(), marks_.checkpoints().end())
                                   : absl::flat_hash_map<int64_t, int64_t>()) {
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
  absl::MutexLock lock(&queue_mu_);
  assert(!stopping_ && "Append during ~Store");
  if (std::this_thread::get_id() != writer_thread_.get_id()) {
    const auto room = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(queue_mu_) {
      return queue_.empty() || queued_rows_ < options_.max_queued_rows;
    };
    queue_mu_.Await(absl::Condition(&room));
  }
  const absl::Time now = absl::Now();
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

    const absl::Time commit_start = absl::Now();
    const std::vector<absl::Status> statuses = CommitGroup(group, refused);
    if (options_.on_commit) {
      size_t rows = 0;
      for (const PendingAppend& append : group) rows += append.rows.size();
      options_.on_commit(absl::Now() - commit_start, rows);
    }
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

namespace {

// A session's log as a group commit finds and grows it.
struct GroupTail {
  bool exists = false;
  SessionRecord record;   // its sessions row, as read at the group's start
  int64_t committed = 0;  // log size before this group
  int64_t size = 0;       // log size with this group's rows
  absl::Status failed;    // an append of the session failed earlier in the group
};

// The statements a group commit runs for its appends, prepared (and cached) on its connection.
struct GroupStatements {
  sqlite3_stmt* select;     // a session's row
  sqlite3_stmt* insert;     // a transition
  sqlite3_stmt* watermark;  // a client's watermark, raised
};

absl::StatusOr<GroupStatements> PrepareGroupStatements(Connection& connection) {
  absl::StatusOr<sqlite3_stmt*> select = connection.Prepare(SelectSessionSql());
  if (!select.ok()) return select.status();
  absl::StatusOr<sqlite3_stmt*> insert = connection.Prepare(absl::StrCat(
      "INSERT INTO transitions (session, ", kLogColumns, ") VALUES (?, ?, ?, ?, ?, ?, ?, ?)"));
  if (!insert.ok()) return insert.status();
  absl::StatusOr<sqlite3_stmt*> watermark = connection.Prepare(
      "INSERT INTO watermarks (session, client_id, seq, checksum) VALUES (?, ?, ?, ?) "
      "ON CONFLICT (session, client_id) DO UPDATE SET seq = excluded.seq, "
      "checksum = excluded.checksum WHERE excluded.seq > seq");
  if (!watermark.ok()) return watermark.status();
  return GroupStatements{*select, *insert, *watermark};
}

// Reads `session`'s row into `tail` with `select` (exists false: there is none).
absl::Status ReadTail(sqlite3_stmt* select, int64_t session, GroupTail& tail) {
  Statement statement(select);
  statement.BindInt64(1, session);
  absl::StatusOr<bool> row = statement.Step("reading a session's log size");
  if (!row.ok()) return row.status();
  tail.exists = *row;
  if (*row) {
    tail.record = SessionFromRow(statement);
    tail.committed = tail.size = tail.record.log_size;
  }
  return absl::OkStatus();
}

// Why `rows` are not appended to `tail`, the log of `session`, in this group (OK: they are).
// A NaN reward refuses the session's later appends of the group too.
absl::Status RefusalOf(int64_t session, const std::vector<Transition>& rows, GroupTail& tail) {
  if (!tail.exists) return Annotate(NoSession(session), "appending");
  // Rewriting a damaged row's checksum would make the damage look whole.
  if (!tail.record.damage.ok()) return tail.record.damage;
  if (!tail.failed.ok()) return RefusedAfter(session, tail.failed);
  // Checked here: inserted, a NaN would fail the whole group.
  if (absl::Status s = CheckRewards(rows, absl::StrCat("appending to session ", session, ": "));
      !s.ok()) {
    tail.failed = s;
    return s;
  }
  return absl::OkStatus();
}

// Inserts `rows` at the end of `tail`, the log of `session`, and raises the watermark of
// `client_id` (empty: none) to `client_seq`. An error rolls the whole group back.
absl::Status AppendToTail(const GroupStatements& statements, int64_t session,
                          const std::vector<Transition>& rows, const std::string& client_id,
                          int64_t client_seq, GroupTail& tail) {
  for (const Transition& t : rows) {
    absl::Status status = InsertTransition(statements.insert, session, tail.size, t);
    if (!status.ok()) {
      return Annotate(status, absl::StrCat("session ", session, ", log index ", tail.size));
    }
    ++tail.size;
  }
  if (client_id.empty()) return absl::OkStatus();
  Statement statement(statements.watermark);
  statement.BindInt64(1, session);
  statement.BindText(2, client_id);
  statement.BindInt64(3, client_seq);
  statement.BindInt64(4, WatermarkChecksum(client_id, client_seq));
  return statement.Run("raising a watermark");
}

// The new log size (and the row's checksum) of each session of `tails` that the group grew.
absl::Status WriteLogSizes(Connection& connection,
                           const absl::flat_hash_map<int64_t, GroupTail>& tails) {
  for (const auto& [session, tail] : tails) {
    if (tail.size == tail.committed) continue;
    SessionRecord grown = tail.record;
    grown.log_size = tail.size;
    absl::Status status =
        Run(connection, "UPDATE sessions SET log_size = ?, checksum = ? WHERE id = ?",
            "updating a log size", [&, id = session](Statement& s) {
              s.BindInt64(1, grown.log_size);
              s.BindInt64(2, SessionChecksum(grown));
              s.BindInt64(3, id);
            });
    if (!status.ok()) return status;
  }
  return absl::OkStatus();
}

}  // namespace

std::vector<absl::Status> Store::CommitGroup(const std::deque<PendingAppend>& group,
                                             const std::vector<absl::Status>& refused) {
  std::vector<absl::Status> statuses = refused;
  size_t rows = 0;
  for (const PendingAppend& append : group) rows += append.rows.size();
  absl::flat_hash_map<int64_t, GroupTail> tails;

  auto body = [&]() -> absl::Status {
    write_mu_.AssertHeld();  // run below, under write_lock (for -Wthread-safety)
    absl::StatusOr<GroupStatements> statements = PrepareGroupStatements(*writer_);
    if (!statements.ok()) return statements.status();
    for (size_t i = 0; i < group.size(); ++i) {
      const PendingAppend& append = group[i];
      if (!statuses[i].ok()) continue;  // refused
      auto [tail, inserted] = tails.try_emplace(append.session);
      if (inserted) {
        if (absl::Status s = ReadTail(statements->select, append.session, tail->second); !s.ok()) {
          return s;
        }
      }
      statuses[i] = RefusalOf(append.session, append.rows, tail->second);
      if (!statuses[i].ok()) continue;
      if (absl::Status s = AppendToTail(*statements, append.session, append.rows, append.client_id,
                                        append.client_seq, tail->second);
          !s.ok()) {
        return s;
      }
    }
    if (absl::Status s = WriteLogSizes(*writer_, tails); !s.ok()) return s;
    return WriteGeneration(*writer_, generation_ + 1);
  };

  absl::Status status;
  {
    absl::MutexLock write_lock(&write_mu_);
    status = writer_->Transaction(/*write=*/true, "committing", body);
    if (status.ok()) {
      std::vector<std::pair<int64_t, int64_t>> sizes;
      for (const auto& [session, tail] : tails) {
        if (tail.size != tail.committed) sizes.emplace_back(session, tail.size);
      }
      Acknowledge(sizes);
    }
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

absl::Status Store::WriteTransaction(absl::string_view what, absl::FunctionRef<absl::Status()> body,
                                     const LogSizes* sizes) {
  absl::MutexLock write_lock(&write_mu_);
  checkpoint_marks_.clear();
  absl::Status status = reader_->Transaction(/*write=*/true, what, [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the callers hold it (for -Wthread-safety)
    write_mu_.AssertHeld();
    absl::Status s = body();
    if (!s.ok()) return s;
    return WriteGeneration(*reader_, generation_ + 1);
  });
  if (!status.ok()) {
    checkpoint_marks_.clear();
    return status;
  }
  Acknowledge(sizes != nullptr ? *sizes : LogSizes());
  return status;
}

void Store::Acknowledge(const LogSizes& sizes) {
  ++generation_;  // the commit just made wrote it
  absl::MutexLock lock(&marks_mu_);
  marks_.set_generation(generation_);
  for (const auto& [session, size] : sizes) {
    unconfirmed_.erase(session);
    if (size < 0) {
      unconfirmed_checkpoints_.erase(session);
      marks_.Erase(session);
    } else {
      marks_.Set(session, size);
    }
  }
  for (const auto& [session, checksum] : checkpoint_marks_) {
    unconfirmed_checkpoints_.erase(session);
    if (checksum.has_value()) {
      marks_.SetCheckpoint(session, *checksum);
    } else {
      marks_.EraseCheckpoint(session);
    }
  }
  checkpoint_marks_.clear();
  // Without the file nothing is checked at the next open; a stale one would raise a false alarm.
  if (!marks_.Save().ok()) std::remove(marks_.path().c_str());
}

absl::Status Store::CheckCheckpointAcknowledged(const SessionRecord& record,
                                                std::optional<int64_t> checksum) {
  absl::MutexLock lock(&marks_mu_);
  const auto unconfirmed = unconfirmed_checkpoints_.find(record.id);
  if (unconfirmed == unconfirmed_checkpoints_.end() || unconfirmed->second == checksum) {
    return absl::OkStatus();
  }
  return absl::DataLossError(absl::StrCat(
      "session '", record.name, "' (id ", record.id, "): ",
      checksum.has_value() ? "its checkpoint is not the one acknowledged last"
                           : "it has no checkpoint, one was acknowledged",
      " (", marks_.path(),
      "): the database lost the commit that held it (a damaged or missing WAL); repair the "
      "session to serve it with what is kept"));
}

absl::Status Store::CheckAcknowledged(const SessionRecord& record) {
  absl::MutexLock lock(&marks_mu_);
  const auto unconfirmed = unconfirmed_.find(record.id);
  if (unconfirmed == unconfirmed_.end() || unconfirmed->second <= record.log_size) {
    return absl::OkStatus();
  }
  const int64_t acknowledged = unconfirmed->second;
  return absl::DataLossError(absl::StrCat("session '", record.name, "' (id ", record.id,
                                          "): the log holds ", record.log_size, " transitions but ",
                                          acknowledged, " were acknowledged (", marks_.path(),
                                          "): the database lost committed writes"));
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

absl::StatusOr<SessionRecord> Store::GetSession(int64_t id) {
  absl::MutexLock lock(&reader_mu_);
  return LoadSession(*reader_, id);
}

absl::Status Store::DeleteSession(int64_t id) {
  DrainAppends();
  absl::ReleasableMutexLock lock(&reader_mu_);
  const LogSizes gone = {{id, -1}};
  const absl::Status status = WriteTransaction(
      absl::StrCat("deleting session ", id),
      [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> session = LoadSessionAsIs(*reader_, id);
        if (!session.ok()) return session.status();
        if (absl::Status s = DeleteSessionContent(*reader_, id); !s.ok()) return s;
        return Run(*reader_, "DELETE FROM sessions WHERE id = ?", "deleting a session",
                   [&](Statement& s) { s.BindInt64(1, id); });
      },
      &gone);
  lock.Release();
  if (!status.ok()) return status;
  AcceptAppends(id);
  ReclaimFreePages().IgnoreError();  // the delete stands; pages not given back stay free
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
            "SELECT client_id, seq, checksum FROM watermarks WHERE session = ? "
            "ORDER BY client_id");
        if (!stmt.ok()) return stmt.status();
        Statement statement(*stmt);
        statement.BindInt64(1, session);
        for (;;) {
          absl::StatusOr<bool> row = statement.Step("reading watermarks");
          if (!row.ok()) return row.status();
          if (!*row) return absl::OkStatus();
          watermarks.emplace_back(statement.ColumnString(0), statement.ColumnInt64(1));
          if (!Matches(statement, 2,
                       WatermarkChecksum(watermarks.back().first, watermarks.back().second))) {
            return Damaged(absl::StrCat("session '", record->name, "' (id ", session,
                                        "): the watermark of client '", watermarks.back().first,
                                        "'"));
          }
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
    if (absl::Status s = CheckAcknowledged(*record); !s.ok()) return s;
    {
      // Rows past the recorded size: a size that shrank by damage would hide them.
      absl::StatusOr<sqlite3_stmt*> beyond =
          reader_->Prepare("SELECT idx FROM transitions WHERE session = ? AND idx >= ? LIMIT 1");
      if (!beyond.ok()) return beyond.status();
      Statement statement(*beyond);
      statement.BindInt64(1, session);
      statement.BindInt64(2, record->log_size);
      absl::StatusOr<bool> row = statement.Step("reading the end of a log");
      if (!row.ok()) return row.status();
      if (*row) {
        return absl::DataLossError(absl::StrCat("session '", record->name, "' (id ", session,
                                                "): its log holds index ", statement.ColumnInt64(0),
                                                " beyond its recorded size ", record->log_size));
      }
    }
    absl::StatusOr<LogStart> start =
        ReadStart(*reader_, "log_starts", "session", session, SessionName(*record));
    if (!start.ok()) return start.status();
    const int64_t from = std::max(first, start->index);
    absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
        absl::StrCat("SELECT ", kLogColumns,
                     " FROM transitions WHERE session = ? AND idx >= ? AND idx < ? ORDER BY idx"));
    if (!stmt.ok()) return stmt.status();
    Statement statement(*stmt);
    statement.BindInt64(1, session);
    statement.BindInt64(2, from);
    statement.BindInt64(3, record->log_size);
    return ReadTransitions(statement, absl::StrCat("session ", session), from, record->log_size,
                           fn);
  });
}

absl::Status Store::PutCheckpoint(int64_t session, const CheckpointRecord& checkpoint,
                                  const LogStart* trim) {
  DrainAppends();
  absl::ReleasableMutexLock lock(&reader_mu_);
  const absl::Status status = WriteTransaction(
      absl::StrCat("putting the checkpoint of session ", session), [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
        if (!record.ok()) return record.status();
        if (checkpoint.log_size < 0 || checkpoint.log_size > record->log_size) {
          return absl::OutOfRangeError(absl::StrCat("checkpoint log_size ", checkpoint.log_size,
                                                    " is outside [0, ", record->log_size,
                                                    "], the durable log of session ", session));
        }
        if (trim != nullptr) {
          absl::Status s = TrimLog(*reader_, *record, checkpoint.log_size, *trim);
          if (!s.ok()) return s;
        }
        write_mu_.AssertHeld();  // WriteTransaction holds it (for -Wthread-safety)
        int64_t checksum = 0;
        if (absl::Status s = WriteCheckpoint(*reader_, session, checkpoint, &checksum); !s.ok()) {
          return s;
        }
        checkpoint_marks_.emplace_back(session, checksum);
        return absl::OkStatus();
      });
  lock.Release();
  if (!status.ok() || trim == nullptr) return status;
  // The checkpoint stands: rows left before the start are deleted by the next compaction, and
  // pages not given back stay free.
  if (DeleteBeforeStart(session, trim->index).ok()) ReclaimFreePages().IgnoreError();
  return status;
}

absl::Status Store::DeleteBeforeStart(int64_t session, int64_t start) {
  const std::string lowest = absl::StrCat("SELECT coalesce(min(idx), -1) FROM transitions WHERE ",
                                          "session = ", session, " AND idx < ", start);
  for (;;) {
    // The appends queued meanwhile are committed first: a mutex released and taken again at
    // once would let the writer thread wait out several batches.
    DrainAppends();
    absl::MutexLock lock(&reader_mu_);
    absl::StatusOr<int64_t> first = reader_->QueryInt(lowest.c_str(), "finding rows to compact");
    if (!first.ok()) return first.status();
    if (*first < 0) return absl::OkStatus();
    absl::Status status = WriteTransaction(
        absl::StrCat("compacting the log of session ", session), [&]() -> absl::Status {
          reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
          return Run(*reader_, "DELETE FROM transitions WHERE session = ? AND idx >= ? AND idx < ?",
                     "compacting the log", [&](Statement& s) {
                       s.BindInt64(1, session);
                       s.BindInt64(2, *first);
                       s.BindInt64(3, std::min(start, *first + kTrimBatchRows));
                     });
        });
    if (!status.ok()) return status;
  }
}

absl::StatusOr<LogStart> Store::GetLogStart(int64_t session) {
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<LogStart> start;
  absl::Status status =
      reader_->Transaction(/*write=*/false, "reading a log start", [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
        if (!record.ok()) return record.status();
        start = ReadStart(*reader_, "log_starts", "session", session, SessionName(*record));
        return start.status();
      });
  if (!status.ok()) return status;
  return start;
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
            "SELECT length(agent_state), log_size, created_unix_micros, steps, episodes, "
            "ingested, checksum FROM checkpoints WHERE session = ?");
        if (!stmt.ok()) return stmt.status();
        Statement statement(*stmt);
        statement.BindInt64(1, session);
        absl::StatusOr<bool> row = statement.Step("reading a checkpoint");
        if (!row.ok()) return row.status();
        if (!*row) {
          if (absl::Status s = CheckCheckpointAcknowledged(*record, std::nullopt); !s.ok()) {
            return s;
          }
          return absl::NotFoundError(absl::StrCat("session ", session, " has no checkpoint"));
        }
        checkpoint = {"",
                      statement.ColumnInt64(1),
                      statement.ColumnInt64(2),
                      statement.ColumnInt64(3),
                      statement.ColumnInt64(4),
                      statement.ColumnInt64(5)};
        // Read into its string in place (no SQLite value of the whole blob beside it).
        checkpoint.agent_state.reserve(static_cast<size_t>(statement.ColumnInt64(0)));
        if (absl::Status s = reader_->ReadBlob("checkpoints", "agent_state", session,
                                               [&](absl::string_view chunk) {
                                                 checkpoint.agent_state.append(chunk.data(),
                                                                               chunk.size());
                                               });
            !s.ok()) {
          return s;
        }
        if (!Matches(statement, 6, CheckpointChecksum(session, checkpoint))) {
          return Damaged(
              absl::StrCat("session '", record->name, "' (id ", session, "): its checkpoints row"));
        }
        return CheckCheckpointAcknowledged(*record, statement.ColumnInt64(6));
      });
  if (!status.ok()) return status;
  return checkpoint;
}

// ---- Snapshots ----

namespace {

// The session a snapshot of `log_size` rows named `name` is taken of: NOT_FOUND, OUT_OF_RANGE
// past its durable log, ALREADY_EXISTS when the name is taken.
absl::StatusOr<SessionRecord> SnapshotSource(Connection& connection, int64_t session,
                                             absl::string_view name, int64_t log_size) {
  absl::StatusOr<SessionRecord> record = LoadSession(connection, session);
  if (!record.ok()) return record.status();
  if (log_size < 0 || log_size > record->log_size) {
    return absl::OutOfRangeError(absl::StrCat("snapshot log_size ", log_size, " is outside [0, ",
                                              record->log_size, "], the durable log of session ",
                                              session));
  }
  absl::StatusOr<SnapshotRecord> existing = LoadSnapshot(connection, name, /*as_is=*/true);
  if (existing.ok()) {
    return absl::AlreadyExistsError(absl::StrCat("snapshot \"", name, "\" already exists"));
  }
  if (existing.status().code() != absl::StatusCode::kNotFound) return existing.status();
  return record;
}

// Inserts the row of `*snapshot` (its id chosen here, as AUTOINCREMENT would, so that the row is
// written once with its checksum), then `agent_state` into it with incremental blob I/O: neither
// a copy of the agent state nor an UPDATE that would read the whole row back.
absl::Status InsertSnapshotRow(Connection& connection, absl::string_view agent_state,
                               SnapshotRecord* snapshot) {
  absl::StatusOr<int64_t> last = connection.QueryInt(
      "SELECT max(coalesce((SELECT seq FROM sqlite_sequence WHERE name = 'snapshots'), 0), "
      "coalesce((SELECT max(id) FROM snapshots), 0))",
      "numbering a snapshot");
  if (!last.ok()) return last.status();
  snapshot->id = *last + 1;
  absl::Status inserted =
      Run(connection,
          "INSERT INTO snapshots (id, name, session_name, options, agent_state, log_size, "
          "created_unix_micros, request_id, checksum, steps, episodes, ingested) "
          "VALUES (?, ?, ?, ?, ?, ?, ?, NULLIF(?, ''), ?, ?, ?, ?)",
          "inserting a snapshot", [&](Statement& s) {
            s.BindInt64(1, snapshot->id);
            s.BindText(2, snapshot->name);
            s.BindText(3, snapshot->session_name);
            s.BindBlob(4, snapshot->options);
            s.BindZeroBlob(5, agent_state.size());
            s.BindInt64(6, snapshot->log_size);
            s.BindInt64(7, snapshot->created_unix_micros);
            s.BindText(8, snapshot->request_id);
            s.BindInt64(9, SnapshotChecksum(*snapshot, agent_state));
            s.BindInt64(10, snapshot->counters.steps);
            s.BindInt64(11, snapshot->counters.episodes);
            s.BindInt64(12, snapshot->counters.ingested);
          });
  if (!inserted.ok()) return inserted;
  return connection.WriteBlob("snapshots", "agent_state", snapshot->id, agent_state);
}

// Copies the log of `record` up to the snapshot's log_size, and its start, to the snapshot's.
absl::Status CopyLogToSnapshot(Connection& connection, const SessionRecord& record,
                               const SnapshotRecord& snapshot) {
  absl::StatusOr<LogStart> start =
      ReadStart(connection, "log_starts", "session", record.id, SessionName(record));
  if (!start.ok()) return start.status();
  if (snapshot.log_size < start->index) {
    return absl::OutOfRangeError(absl::StrCat("snapshot log_size ", snapshot.log_size,
                                              " is before the start ", start->index,
                                              " of the compacted log of session ", record.id));
  }
  if (start->index > 0) {
    if (absl::Status s =
            WriteStart(connection, "snapshot_log_starts", "snapshot", snapshot.id, *start);
        !s.ok()) {
      return s;
    }
  }
  return Run(
      connection,
      absl::StrCat("INSERT INTO snapshot_transitions (snapshot, ", kLogColumns, ") SELECT ?, ",
                   kLogColumns, " FROM transitions WHERE session = ? AND idx < ?"),
      "copying the log", [&](Statement& s) {
        s.BindInt64(1, snapshot.id);
        s.BindInt64(2, record.id);
        s.BindInt64(3, snapshot.log_size);
      });
}

}  // namespace

absl::StatusOr<SnapshotRecord> Store::CreateSnapshot(
    absl::string_view name, int64_t session, absl::string_view options,
    absl::string_view agent_state, int64_t log_size, const ClientWatermarks& watermarks,
    absl::string_view request_id, const SessionCounters& counters) {
  if (name.empty()) return absl::InvalidArgumentError("a snapshot name must not be empty");
  DrainAppends();
  absl::MutexLock lock(&reader_mu_);
  SnapshotRecord snapshot{0,       std::string(name), "",          std::string(options),
                          "",      log_size,          NowMicros(), std::string(request_id),
                          counters};
  absl::Status status = WriteTransaction(
      absl::StrCat("creating snapshot \"", name, "\" of session ", session), [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = SnapshotSource(*reader_, session, name, log_size);
        if (!record.ok()) return record.status();
        snapshot.session_name = record->name;
        if (absl::Status s = InsertSnapshotRow(*reader_, agent_state, &snapshot); !s.ok()) {
          return s;
        }
        if (absl::Status s = WriteWatermarks(*reader_, "snapshot_watermarks", "snapshot",
                                             snapshot.id, watermarks);
            !s.ok()) {
          return s;
        }
        return CopyLogToSnapshot(*reader_, *record, snapshot);
      });
  if (!status.ok()) return status;
  return snapshot;
}

absl::StatusOr<std::vector<SnapshotRecord>> Store::ListSnapshots() {
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<sqlite3_stmt*> stmt =
      reader_->Prepare(absl::StrCat("SELECT ", kSnapshotColumns, " FROM snapshots ORDER BY name"));
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  std::vector<SnapshotRecord> snapshots;
  for (;;) {
    absl::StatusOr<bool> row = statement.Step("listing the snapshots");
    if (!row.ok()) return row.status();
    if (!*row) break;
    absl::StatusOr<SnapshotRecord> snapshot = SnapshotFromRow(statement);
    if (!snapshot.ok()) return snapshot.status();
    snapshot->agent_state.clear();
    snapshots.push_back(*std::move(snapshot));
  }
  return snapshots;
}

absl::StatusOr<SnapshotRecord> Store::GetSnapshot(absl::string_view name) {
  absl::MutexLock lock(&reader_mu_);
  return LoadSnapshot(*reader_, name);
}

absl::Status Store::ReadSnapshotLog(
    absl::string_view name, const std::function<absl::Status(int64_t, const Transition&)>& fn) {
  absl::MutexLock lock(&reader_mu_);
  return reader_->Transaction(/*write=*/false, "reading a snapshot's log", [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    absl::StatusOr<SnapshotRecord> snapshot = LoadSnapshot(*reader_, name);
    if (!snapshot.ok()) return snapshot.status();
    const std::string owner = absl::StrCat("snapshot \"", name, "\"");
    absl::StatusOr<LogStart> start =
        ReadStart(*reader_, "snapshot_log_starts", "snapshot", snapshot->id, owner);
    if (!start.ok()) return start.status();
    absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
        absl::StrCat("SELECT ", kLogColumns,
                     " FROM snapshot_transitions WHERE snapshot = ? AND idx >= ? AND idx < ? "
                     "ORDER BY idx"));
    if (!stmt.ok()) return stmt.status();
    Statement statement(*stmt);
    statement.BindInt64(1, snapshot->id);
    statement.BindInt64(2, start->index);
    statement.BindInt64(3, snapshot->log_size);
    return ReadTransitions(statement, owner, start->index, snapshot->log_size, fn);
  });
}

absl::StatusOr<LogStart> Store::GetSnapshotLogStart(absl::string_view name) {
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<LogStart> start;
  absl::Status status = reader_->Transaction(
      /*write=*/false, "reading a snapshot's log start", [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SnapshotRecord> snapshot = LoadSnapshot(*reader_, name);
        if (!snapshot.ok()) return snapshot.status();
        start = ReadStart(*reader_, "snapshot_log_starts", "snapshot", snapshot->id,
                          absl::StrCat("snapshot \"", name, "\""));
        return start.status();
      });
  if (!status.ok()) return status;
  return start;
}

absl::Status Store::DeleteWatermarks(int64_t session, const std::vector<std::string>& clients) {
  absl::MutexLock lock(&reader_mu_);
  return WriteTransaction("forgetting expired clients", [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    absl::StatusOr<SessionRecord> record = LoadSession(*reader_, session);
    if (!record.ok()) return record.status();
    for (const std::string& client : clients) {
      absl::Status status =
          Run(*reader_, "DELETE FROM watermarks WHERE session = ? AND client_id = ?",
              "forgetting an expired client", [&](Statement& s) {
                s.BindInt64(1, session);
                s.BindText(2, client);
              });
      if (!status.ok()) return status;
    }
    return absl::OkStatus();
  });
}

absl::Status Store::DeleteSnapshot(absl::string_view name) {
  absl::ReleasableMutexLock lock(&reader_mu_);
  const absl::Status deleted =
      WriteTransaction(absl::StrCat("deleting snapshot \"", name, "\""), [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SnapshotRecord> snapshot = LoadSnapshot(*reader_, name, /*as_is=*/true);
        if (!snapshot.ok()) return snapshot.status();
        for (const char* sql : {"DELETE FROM snapshot_transitions WHERE snapshot = ?",
                                "DELETE FROM snapshot_watermarks WHERE snapshot = ?",
                                "DELETE FROM snapshot_log_starts WHERE snapshot = ?",
                                "DELETE FROM snapshots WHERE id = ?"}) {
          absl::Status status = Run(*reader_, sql, "deleting a snapshot",
                                    [&](Statement& s) { s.BindInt64(1, snapshot->id); });
          if (!status.ok()) return status;
        }
        return absl::OkStatus();
      });
  lock.Release();
  if (deleted.ok()) ReclaimFreePages().IgnoreError();  // the delete stands
  return deleted;
}

absl::StatusOr<SessionRecord> Store::CreateSessionFromSnapshot(absl::string_view snapshot,
                                                               absl::string_view new_name,
                                                               absl::string_view request_id) {
  if (new_name.empty()) return absl::InvalidArgumentError("a session name must not be empty");
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<SessionRecord> session;
  LogSizes sizes;
  absl::Status status = WriteTransaction(
      absl::StrCat("restoring snapshot \"", snapshot, "\" into a new session \"", new_name, "\""),
      [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SnapshotRecord> source = LoadSnapshot(*reader_, snapshot);
        if (!source.ok()) return source.status();
        session =
            InsertSession(*reader_, ids_, new_name, source->options, source->log_size, request_id);
        if (!session.ok()) return session.status();
        sizes = {{session->id, session->log_size}};
        write_mu_.AssertHeld();  // WriteTransaction holds it (for -Wthread-safety)
        int64_t checksum = 0;
        if (absl::Status s = RestoreContent(*reader_, *source, session->id, &checksum); !s.ok()) {
          return s;
        }
        checkpoint_marks_.emplace_back(session->id, checksum);
        return absl::OkStatus();
      },
      &sizes);
  if (!status.ok()) return status;
  return session;
}

absl::StatusOr<SessionRecord> Store::ReplaceSessionFromSnapshot(absl::string_view snapshot,
                                                                int64_t session,
                                                                absl::string_view request_id) {
  DrainAppends();
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<SessionRecord> record;
  LogSizes sizes;
  absl::Status status = WriteTransaction(
      absl::StrCat("restoring snapshot \"", snapshot, "\" into session ", session),
      [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SnapshotRecord> source = LoadSnapshot(*reader_, snapshot);
        if (!source.ok()) return source.status();
        record = LoadSessionAsIs(*reader_, session);
        if (!record.ok()) return record.status();
        absl::Status replaced = DeleteSessionContent(*reader_, session);
        if (!replaced.ok()) return replaced;
        write_mu_.AssertHeld();  // WriteTransaction holds it (for -Wthread-safety)
        int64_t checksum = 0;
        replaced = RestoreContent(*reader_, *source, session, &checksum);
        if (!replaced.ok()) return replaced;
        checkpoint_marks_.emplace_back(session, checksum);
        record->options = source->options;
        record->log_size = source->log_size;
        record->request_id = std::string(request_id);
        record->damage = absl::OkStatus();
        sizes = {{session, record->log_size}};
        return Run(*reader_,
                   "UPDATE sessions SET options = ?, log_size = ?, request_id = NULLIF(?, ''), "
                   "checksum = ? WHERE id = ?",
                   "updating the session", [&](Statement& s) {
                     s.BindBlob(1, record->options);
                     s.BindInt64(2, record->log_size);
                     s.BindText(3, record->request_id);
                     s.BindInt64(4, SessionChecksum(*record));
                     s.BindInt64(5, session);
                   });
      },
      &sizes);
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

absl::Status Store::ReclaimFreePages() {
  for (int64_t before = std::numeric_limits<int64_t>::max();;) {
    DrainAppends();  // as DeleteBeforeStart: the appends queued meanwhile go first
    absl::MutexLock lock(&reader_mu_);
    absl::MutexLock write_lock(&write_mu_);
    absl::StatusOr<int64_t> free =
        reader_->QueryInt("PRAGMA freelist_count", "counting the free pages");
    if (!free.ok()) return free.status();
    // None left, or none given back (a file whose auto_vacuum is not INCREMENTAL).
    if (*free == 0 || *free >= before) return absl::OkStatus();
    before = *free;
    // Committed on its own: it changes no row, so the generation (log_marks.h) stays.
    const std::string step = absl::StrCat("PRAGMA incremental_vacuum(", kVacuumStepPages, ")");
    if (absl::Status s = reader_->Exec(step.c_str(), "giving free pages back"); !s.ok()) return s;
  }
}

void Store::AcceptAppends(int64_t session) {
  absl::MutexLock lock(&queue_mu_);
  failed_.erase(session);
}

// ---- Check ----

std::string ToString(const Finding& finding) {
  std::string line = finding.table;
  if (!finding.owner.empty()) absl::StrAppend(&line, ", ", finding.owner);
  if (finding.row >= 0) absl::StrAppend(&line, ", row ", finding.row);
  absl::StrAppend(&line, ": ", finding.what);
  return line;
}

namespace {

// Runs `sql` (its `?` bound to `owner` if given) and calls fn for each row; its failure, or a
// DATA_LOSS of SQLite's (a page it cannot read), becomes a finding of `table`.
template <typename Fn>
absl::Status EachRow(Connection& connection, absl::string_view sql, absl::string_view table,
                     std::optional<int64_t> owner, std::vector<Finding>& findings, Fn fn) {
  absl::StatusOr<sqlite3_stmt*> stmt = connection.Prepare(sql);
  if (!stmt.ok()) return stmt.status();
  Statement statement(*stmt);
  if (owner.has_value()) statement.BindInt64(1, *owner);
  for (;;) {
    absl::StatusOr<bool> row = statement.Step(absl::StrCat("checking ", table));
    if (!row.ok()) {
      if (!absl::IsDataLoss(row.status())) return row.status();
      findings.push_back({std::string(table), "", -1, std::string(row.status().message())});
      return absl::OkStatus();
    }
    if (!*row) return absl::OkStatus();
    fn(statement);
  }
}

// Checks the log of one session or snapshot: every row's checksum, the indices [first, size)
// (first: the log's start).
absl::Status CheckLog(Connection& connection, absl::string_view table,
                      absl::string_view owner_column, int64_t id, const std::string& owner,
                      int64_t first, int64_t size, std::vector<Finding>& findings) {
  const size_t found_before = findings.size();
  int64_t expected = first;
  Transition t;
  absl::Status status = EachRow(
      connection,
      absl::StrCat("SELECT ", kLogColumns, " FROM ", table, " WHERE ", owner_column,
                   " = ? ORDER BY idx"),
      table, id, findings, [&](const Statement& row) {
        const int64_t idx = row.ColumnInt64(0);
        // A compaction's rows not deleted yet (Store::DeleteBeforeStart): nobody's.
        if (idx < first) return;
        if (idx != expected) {
          findings.push_back({std::string(table), owner, expected,
                              absl::StrCat("missing (the next index is ", idx, ")")});
        }
        expected = idx + 1;
        if (idx >= size) {
          findings.push_back(
              {std::string(table), owner, idx, absl::StrCat("beyond the recorded size ", size)});
        }
        if (absl::Status s = DecodeRow(row, owner, &t); !s.ok()) {
          findings.push_back({std::string(table), owner, idx, "does not match its checksum"});
        }
      });
  if (!status.ok()) return status;
  if (expected < size) {
    findings.push_back({std::string(table), owner, expected,
                        absl::StrCat("the log ends here, its recorded size is ", size)});
  }
  if (std::string(owner_column) == "session") {
    for (size_t i = found_before; i < findings.size(); ++i) findings[i].session = id;
  }
  return absl::OkStatus();
}

// The start of a log as Check reads it: a damaged record is a finding (and the log is checked
// from 0, so that its rows show).
absl::StatusOr<int64_t> CheckedStart(Connection& connection, absl::string_view table,
                                     absl::string_view owner_column, int64_t id,
                                     const std::string& owner, std::vector<Finding>& findings) {
  absl::StatusOr<LogStart> start = ReadStart(connection, table, owner_column, id, owner);
  if (start.ok()) return start->index;
  if (!absl::IsDataLoss(start.status())) return start.status();
  findings.push_back({std::string(table), owner, -1, "does not match its checksum",
                      std::string(owner_column) == "session" ? id : 0});
  return 0;
}

// The names Check gives the owners of rows, by session id.
class SessionNames {
 public:
  void Add(const SessionRecord& r) { names_[r.id] = SessionName(r); }
  bool Contains(int64_t id) const { return names_.contains(id); }
  std::string Of(int64_t id) const {
    const auto it = names_.find(id);
    return it != names_.end() ? it->second : absl::StrCat("unknown session id ", id);
  }

 private:
  absl::flat_hash_map<int64_t, std::string> names_;
};

// Every sessions row that can be read, its checksum's damage in each record.
absl::StatusOr<std::vector<SessionRecord>> ReadSessionsToCheck(Connection& connection,
                                                               std::vector<Finding>& findings) {
  std::vector<SessionRecord> sessions;
  absl::Status s = EachRow(connection, absl::StrCat("SELECT ", kSessionColumns, " FROM sessions"),
                           "sessions", std::nullopt, findings,
                           [&](const Statement& row) { sessions.push_back(SessionFromRow(row)); });
  if (!s.ok()) return s;
  return sessions;
}

// Each session's row, its log held to `acknowledged` (a finding when not OK), its log's start
// and its log.
absl::Status CheckSessions(Connection& connection, const std::vector<SessionRecord>& sessions,
                           absl::FunctionRef<absl::Status(const SessionRecord&)> acknowledged,
                           std::vector<Finding>& findings) {
  for (const SessionRecord& r : sessions) {
    if (!r.damage.ok()) {
      findings.push_back({"sessions", SessionName(r), -1, "does not match its checksum", r.id});
    }
    if (absl::Status lost = acknowledged(r); !lost.ok()) {
      findings.push_back({"sessions", SessionName(r), -1, std::string(lost.message()), r.id});
    }
    absl::StatusOr<int64_t> first =
        CheckedStart(connection, "log_starts", "session", r.id, SessionName(r), findings);
    if (!first.ok()) return first.status();
    absl::Status s = CheckLog(connection, "transitions", "session", r.id, SessionName(r), *first,
                              r.log_size, findings);
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

// Log rows whose session is gone.
absl::Status CheckOrphanRows(Connection& connection, const SessionNames& names,
                             std::vector<Finding>& findings) {
  return EachRow(
      connection,
      "SELECT DISTINCT session FROM transitions WHERE session NOT IN "
      "(SELECT id FROM sessions)",
      "transitions", std::nullopt, findings, [&](const Statement& row) {
        findings.push_back({"transitions", names.Of(row.ColumnInt64(0)), -1, "rows of no session"});
      });
}

// Each checkpoint's checksum; the checksums stored, by session.
absl::StatusOr<absl::flat_hash_map<int64_t, int64_t>> CheckCheckpoints(
    Connection& connection, const SessionNames& names, std::vector<Finding>& findings) {
  absl::flat_hash_map<int64_t, int64_t> checksums;
  absl::Status s = EachRow(
      connection,
      "SELECT session, agent_state, log_size, created_unix_micros, steps, episodes, "
      "ingested, checksum FROM checkpoints",
      "checkpoints", std::nullopt, findings, [&](const Statement& row) {
        const CheckpointRecord c{row.ColumnString(1), row.ColumnInt64(2), row.ColumnInt64(3),
                                 row.ColumnInt64(4),  row.ColumnInt64(5), row.ColumnInt64(6)};
        checksums[row.ColumnInt64(0)] = row.ColumnInt64(7);
        if (!Matches(row, 7, CheckpointChecksum(row.ColumnInt64(0), c))) {
          findings.push_back({"checkpoints", names.Of(row.ColumnInt64(0)), -1,
                              "does not match its checksum", row.ColumnInt64(0)});
        }
      });
  if (!s.ok()) return s;
  return checksums;
}

// Each snapshot's row, its log's start and its log; the snapshots' names as findings give
// them, by id.
absl::StatusOr<absl::flat_hash_map<int64_t, std::string>> CheckSnapshots(
    Connection& connection, std::vector<Finding>& findings) {
  std::vector<std::pair<SnapshotRecord, bool>> snapshots;  // with whether the row is sound
  absl::Status s = EachRow(connection, absl::StrCat("SELECT ", kSnapshotColumns, " FROM snapshots"),
                           "snapshots", std::nullopt, findings, [&](const Statement& row) {
                             absl::StatusOr<SnapshotRecord> r = SnapshotFromRow(row);
                             if (r.ok()) {
                               snapshots.emplace_back(*std::move(r), true);
                             } else {
                               snapshots.emplace_back(IdAndName(row), false);
                             }
                           });
  if (!s.ok()) return s;
  absl::flat_hash_map<int64_t, std::string> snapshot_names;
  for (const auto& [r, sound] : snapshots) {
    const std::string owner = absl::StrCat("snapshot '", r.name, "' (id ", r.id, ")");
    snapshot_names[r.id] = owner;
    if (!sound) {
      findings.push_back({"snapshots", owner, -1, "does not match its checksum"});
      continue;
    }
    absl::StatusOr<int64_t> first =
        CheckedStart(connection, "snapshot_log_starts", "snapshot", r.id, owner, findings);
    if (!first.ok()) return first.status();
    s = CheckLog(connection, "snapshot_transitions", "snapshot", r.id, owner, *first, r.log_size,
                 findings);
    if (!s.ok()) return s;
  }
  return snapshot_names;
}

// Each watermark's checksum, of the sessions and of the snapshots.
absl::Status CheckWatermarks(Connection& connection, const SessionNames& names,
                             const absl::flat_hash_map<int64_t, std::string>& snapshot_names,
                             std::vector<Finding>& findings) {
  for (const auto& table_and_owner : {std::pair<const char*, const char*>{"watermarks", "session"},
                                      {"snapshot_watermarks", "snapshot"}}) {
    // Named, not a structured binding: the row callback below captures `table`.
    const char* const table = table_and_owner.first;
    const char* const owner_column = table_and_owner.second;
    const bool of_sessions = std::string(table) == "watermarks";
    absl::Status s = EachRow(
        connection,
        absl::StrCat("SELECT ", owner_column, ", client_id, seq, checksum FROM ", table), table,
        std::nullopt, findings, [&](const Statement& row) {
          if (Matches(row, 3, WatermarkChecksum(row.ColumnBytes(1), row.ColumnInt64(2)))) return;
          const int64_t id = row.ColumnInt64(0);
          const auto it = snapshot_names.find(id);
          findings.push_back({table,
                              of_sessions ? names.Of(id)
                                          : (it != snapshot_names.end()
                                                 ? it->second
                                                 : absl::StrCat("unknown snapshot id ", id)),
                              -1,
                              absl::StrCat("the watermark of client '", row.ColumnString(1),
                                           "' does not match its checksum"),
                              of_sessions ? id : 0});
        });
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<Finding>> Store::Check() {
  DrainAppends();
  // A connection of its own: the check may take long, and the store's reads and write
  // transactions go on meanwhile (WAL: a reader blocks no writer).
  absl::StatusOr<std::unique_ptr<Connection>> opened =
      Connection::Open(options_.path, kBusyTimeoutMs);
  if (!opened.ok()) return opened.status();
  Connection& connection = **opened;
  std::vector<Finding> findings;
  absl::Status status = connection.Transaction(/*write=*/false, "checking", [&]() -> absl::Status {
    absl::StatusOr<std::vector<std::string>> quick = QuickCheck(connection);
    if (!quick.ok()) return quick.status();
    for (std::string& line : *quick) findings.push_back({"file", "", -1, std::move(line)});
    absl::StatusOr<std::vector<SessionRecord>> sessions = ReadSessionsToCheck(connection, findings);
    if (!sessions.ok()) return sessions.status();
    SessionNames names;
    for (const SessionRecord& r : *sessions) names.Add(r);
    absl::Status s = CheckSessions(
        connection, *sessions, [&](const SessionRecord& r) { return CheckAcknowledged(r); },
        findings);
    if (!s.ok()) return s;
    {
      absl::MutexLock marks_lock(&marks_mu_);
      for (const auto& [id, size] : unconfirmed_) {
        if (names.Contains(id)) continue;
        findings.push_back({"sessions", absl::StrCat("session id ", id), -1,
                            absl::StrCat("missing, with ", size, " acknowledged transitions (",
                                         marks_.path(), ")")});
      }
    }
    if (s = CheckOrphanRows(connection, names, findings); !s.ok()) return s;
    absl::StatusOr<absl::flat_hash_map<int64_t, int64_t>> checkpoint_checksums =
        CheckCheckpoints(connection, names, findings);
    if (!checkpoint_checksums.ok()) return checkpoint_checksums.status();
    for (const SessionRecord& r : *sessions) {
      const auto it = checkpoint_checksums->find(r.id);
      if (absl::Status lost = CheckCheckpointAcknowledged(
              r, it == checkpoint_checksums->end() ? std::nullopt : std::optional(it->second));
          !lost.ok()) {
        findings.push_back({"checkpoints", SessionName(r), -1, std::string(lost.message()), r.id});
      }
    }
    absl::StatusOr<absl::flat_hash_map<int64_t, std::string>> snapshot_names =
        CheckSnapshots(connection, findings);
    if (!snapshot_names.ok()) return snapshot_names.status();
    return CheckWatermarks(connection, names, *snapshot_names, findings);
  });
  if (!status.ok()) {
    // A file SQLite cannot read at all.
    if (absl::IsDataLoss(status)) {
      findings.push_back({"file", "", -1, std::string(status.message())});
      return findings;
    }
    return status;
  }
  return findings;
}

namespace {

// What a repair's scan of a log found.
struct RepairScan {
  int64_t kept = -1;  // the first index not kept
  int64_t end = 0;    // past the last row held, recorded or acknowledged
};

// Scans the log of `session` (`owner` in messages) from `start` for the first row that is
// missing, past `log_size` or fails its checksum; the rows before `start` are deleted first
// (a compaction deleted them: they are none of the log's). `end`: past the last row
// acknowledged.
absl::StatusOr<RepairScan> ScanLogToRepair(Connection& connection, int64_t session,
                                           const std::string& owner, int64_t start,
                                           int64_t log_size, int64_t end) {
  absl::Status s = Run(connection, "DELETE FROM transitions WHERE session = ? AND idx < ?",
                       "dropping rows before the log's start", [&](Statement& st) {
                         st.BindInt64(1, session);
                         st.BindInt64(2, start);
                       });
  if (!s.ok()) return s;
  absl::StatusOr<sqlite3_stmt*> scan = connection.Prepare(
      absl::StrCat("SELECT ", kLogColumns, " FROM transitions WHERE session = ? ORDER BY idx"));
  if (!scan.ok()) return scan.status();
  RepairScan found{-1, end};
  Transition t;
  Statement statement(*scan);
  statement.BindInt64(1, session);
  for (int64_t expected = start;; ++expected) {
    absl::StatusOr<bool> row = statement.Step("reading the log to repair it");
    if (!row.ok()) return row.status();
    if (!*row) {
      if (found.kept < 0) found.kept = std::min(expected, log_size);
      return found;
    }
    const int64_t idx = statement.ColumnInt64(0);
    found.end = std::max(found.end, idx + 1);
    if (found.kept < 0 &&
        (idx != expected || idx >= log_size || !DecodeRow(statement, owner, &t).ok())) {
      found.kept = std::min(expected, log_size);
    }
  }
}

// Whether the checkpoint of `session` (if any) is to be dropped: damaged, or covering rows
// from `kept` on.
absl::StatusOr<bool> CheckpointToDrop(Connection& connection, int64_t session, int64_t kept) {
  absl::StatusOr<sqlite3_stmt*> checkpoint = connection.Prepare(
      "SELECT agent_state, log_size, created_unix_micros, steps, episodes, ingested, "
      "checksum FROM checkpoints WHERE session = ?");
  if (!checkpoint.ok()) return checkpoint.status();
  Statement statement(*checkpoint);
  statement.BindInt64(1, session);
  absl::StatusOr<bool> row = statement.Step("reading the checkpoint to repair it");
  if (!row.ok()) return row.status();
  if (!*row) return false;
  const CheckpointRecord c{statement.ColumnString(0), statement.ColumnInt64(1),
                           statement.ColumnInt64(2),  statement.ColumnInt64(3),
                           statement.ColumnInt64(4),  statement.ColumnInt64(5)};
  return !Matches(statement, 6, CheckpointChecksum(session, c)) || c.log_size > kept;
}

// Drops the watermarks of `session` that fail their checksum, or all of them with
// `rows_dropped`; how many were dropped.
absl::StatusOr<int64_t> DropWatermarksToRepair(Connection& connection, int64_t session,
                                               bool rows_dropped) {
  std::vector<std::string> watermarks;  // client_ids to drop
  absl::StatusOr<sqlite3_stmt*> marks =
      connection.Prepare("SELECT client_id, seq, checksum FROM watermarks WHERE session = ?");
  if (!marks.ok()) return marks.status();
  {
    Statement statement(*marks);
    statement.BindInt64(1, session);
    for (;;) {
      absl::StatusOr<bool> row = statement.Step("reading the watermarks to repair them");
      if (!row.ok()) return row.status();
      if (!*row) break;
      if (rows_dropped ||
          !Matches(statement, 2,
                   WatermarkChecksum(statement.ColumnBytes(0), statement.ColumnInt64(1)))) {
        watermarks.push_back(statement.ColumnString(0));
      }
    }
  }
  for (const std::string& client : watermarks) {
    absl::Status s = Run(connection, "DELETE FROM watermarks WHERE session = ? AND client_id = ?",
                         "dropping a watermark", [&](Statement& st) {
                           st.BindInt64(1, session);
                           st.BindText(2, client);
                         });
    if (!s.ok()) return s;
  }
  return static_cast<int64_t>(watermarks.size());
}

}  // namespace

absl::StatusOr<RepairReport> Store::RepairSession(int64_t session) {
  DrainAppends();
  absl::MutexLock lock(&reader_mu_);
  RepairReport report;
  LogSizes sizes;
  absl::Status status = WriteTransaction(
      absl::StrCat("repairing session ", session),
      [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        absl::StatusOr<SessionRecord> record = LoadSessionAsIs(*reader_, session);
        if (!record.ok()) return record.status();
        if (!record->damage.ok()) {
          return absl::FailedPreconditionError(absl::StrCat(
              record->damage.message(),
              ": its options cannot be trusted; restore a snapshot into it or delete it"));
        }
        const std::string owner = SessionName(*record);
        absl::StatusOr<LogStart> start =
            ReadStart(*reader_, "log_starts", "session", session, owner);
        if (!start.ok()) {
          return absl::FailedPreconditionError(
              absl::StrCat(start.status().message(),
                           ": where its compacted log starts is unknown; restore a snapshot "
                           "into it or delete it"));
        }
        int64_t end = record->log_size;  // past the last row held, recorded or acknowledged
        {
          absl::MutexLock marks_lock(&marks_mu_);
          const auto unconfirmed = unconfirmed_.find(session);
          if (unconfirmed != unconfirmed_.end()) end = std::max(end, unconfirmed->second);
        }
        absl::StatusOr<RepairScan> scan =
            ScanLogToRepair(*reader_, session, owner, start->index, record->log_size, end);
        if (!scan.ok()) return scan.status();
        const int64_t kept = scan->kept;
        report.kept_transitions = kept - start->index;
        report.dropped_transitions = scan->end - kept;
        absl::Status s = Run(*reader_, "DELETE FROM transitions WHERE session = ? AND idx >= ?",
                             "dropping the damaged log", [&](Statement& st) {
                               st.BindInt64(1, session);
                               st.BindInt64(2, kept);
                             });
        if (!s.ok()) return s;
        absl::StatusOr<bool> drop_checkpoint = CheckpointToDrop(*reader_, session, kept);
        if (!drop_checkpoint.ok()) return drop_checkpoint.status();
        report.dropped_checkpoint = *drop_checkpoint;
        if (report.dropped_checkpoint) {
          s = Run(*reader_, "DELETE FROM checkpoints WHERE session = ?", "dropping the checkpoint",
                  [&](Statement& st) { st.BindInt64(1, session); });
          if (!s.ok()) return s;
        }
        absl::StatusOr<int64_t> watermarks =
            DropWatermarksToRepair(*reader_, session, report.dropped_transitions > 0);
        if (!watermarks.ok()) return watermarks.status();
        report.dropped_watermarks = *watermarks;
        // The checkpoint kept (if any) is the session's from now on, even one older than the
        // checkpoint acknowledged last.
        write_mu_.AssertHeld();  // WriteTransaction holds it (for -Wthread-safety)
        checkpoint_marks_.emplace_back(session, std::nullopt);
        record->log_size = kept;
        sizes = {{session, kept}};
        return Run(*reader_, "UPDATE sessions SET log_size = ?, checksum = ? WHERE id = ?",
                   "updating the session", [&](Statement& st) {
                     st.BindInt64(1, kept);
                     st.BindInt64(2, SessionChecksum(*record));
                     st.BindInt64(3, session);
                   });
      },
      &sizes);
  if (!status.ok()) return status;
  AcceptAppends(session);
  return report;
}

// ---- Import staging ----

int64_t Store::BeginStaging() { return next_staging_.fetch_add(1) + 1; }

absl::Status Store::Stage(int64_t staging, int64_t first, const std::vector<Transition>& rows) {
  if (absl::Status s = CheckRewards(rows, ""); !s.ok()) return s;
  absl::MutexLock lock(&reader_mu_);
  return WriteTransaction(absl::StrCat("staging rows of import ", staging), [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    absl::StatusOr<sqlite3_stmt*> insert = reader_->Prepare(absl::StrCat(
        "INSERT INTO import_staging (import, ", kLogColumns, ") VALUES (?, ?, ?, ?, ?, ?, ?, ?)"));
    if (!insert.ok()) return insert.status();
    for (size_t i = 0; i < rows.size(); ++i) {
      if (absl::Status s =
              InsertTransition(*insert, staging, first + static_cast<int64_t>(i), rows[i]);
          !s.ok()) {
        return s;
      }
    }
    return absl::OkStatus();
  });
}

absl::Status Store::ReadStaged(int64_t staging, int64_t size,
                               const std::function<absl::Status(int64_t, const Transition&)>& fn) {
  absl::MutexLock lock(&reader_mu_);
  return reader_->Transaction(/*write=*/false, "reading staged rows", [&]() -> absl::Status {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    absl::StatusOr<sqlite3_stmt*> stmt = reader_->Prepare(
        absl::StrCat("SELECT ", kLogColumns, " FROM import_staging WHERE import = ? ORDER BY idx"));
    if (!stmt.ok()) return stmt.status();
    Statement statement(*stmt);
    statement.BindInt64(1, staging);
    return ReadTransitions(statement, absl::StrCat("import ", staging), 0, size, fn);
  });
}

absl::Status Store::DropStaging(int64_t staging) {
  absl::MutexLock lock(&reader_mu_);
  return WriteTransaction(absl::StrCat("dropping the rows of import ", staging), [&] {
    reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
    return Run(*reader_, "DELETE FROM import_staging WHERE import = ?", "dropping staged rows",
               [&](Statement& s) { s.BindInt64(1, staging); });
  });
}

absl::StatusOr<SessionRecord> Store::CreateSessionFromStaging(const StagedSession& staged,
                                                              const CheckpointRecord& checkpoint,
                                                              const ClientWatermarks& watermarks) {
  if (staged.name.empty()) return absl::InvalidArgumentError("a session name must not be empty");
  if (checkpoint.log_size < 0 || checkpoint.log_size > staged.size) {
    return absl::OutOfRangeError(absl::StrCat("checkpoint log_size ", checkpoint.log_size,
                                              " is outside [0, ", staged.size, "], the log given"));
  }
  if (staged.start.index != 0) {
    return absl::OutOfRangeError(
        absl::StrCat("an imported log starts at index 0, not ", staged.start.index));
  }
  absl::MutexLock lock(&reader_mu_);
  absl::StatusOr<SessionRecord> record;
  LogSizes sizes;
  absl::Status status = WriteTransaction(
      absl::StrCat("creating session \"", staged.name, "\" from import ", staged.staging),
      [&]() -> absl::Status {
        reader_mu_.AssertHeld();  // the caller holds it (for -Wthread-safety)
        // Every staged row, and only those, in [0, size): (import, idx) is the key.
        const std::string count = absl::StrCat(
            "SELECT count(*) * (coalesce(min(idx), 0) >= 0 AND coalesce(max(idx), -1) < ",
            staged.size, ") FROM import_staging WHERE import = ", staged.staging);
        absl::StatusOr<int64_t> held = reader_->QueryInt(count.c_str(), "counting staged rows");
        if (!held.ok()) return held.status();
        if (*held != staged.size) {
          return absl::OutOfRangeError(absl::StrCat(
              "import ", staged.staging, " does not hold the rows [0, ", staged.size, ") alone"));
        }
        record = InsertSession(*reader_, ids_, staged.name, staged.options, staged.size,
                               staged.request_id);
        if (!record.ok()) return record.status();
        // The checksums do not cover the owner: the rows move as they are.
        absl::Status moved =
            Run(*reader_,
                absl::StrCat("INSERT INTO transitions (session, ", kLogColumns, ") SELECT ?, ",
                             kLogColumns, " FROM import_staging WHERE import = ? AND idx < ?"),
                "moving the staged rows into the log", [&](Statement& s) {
                  s.BindInt64(1, record->id);
                  s.BindInt64(2, staged.staging);
                  s.BindInt64(3, staged.size);
                });
        if (!moved.ok()) return moved;
        moved = Run(*reader_, "DELETE FROM import_staging WHERE import = ?", "dropping staged rows",
                    [&](Statement& s) { s.BindInt64(1, staged.staging); });
        if (!moved.ok()) return moved;
        if (absl::Status s =
                WriteWatermarks(*reader_, "watermarks", "session", record->id, watermarks);
            !s.ok()) {
          return s;
        }
        if (staged.start.repeats != 0 || !staged.start.repeated.empty() ||
            staged.start.reward_min <= staged.start.reward_max) {
          if (absl::Status s =
                  WriteStart(*reader_, "log_starts", "session", record->id, staged.start);
              !s.ok()) {
            return s;
          }
        }
        sizes = {{record->id, staged.size}};
        write_mu_.AssertHeld();  // WriteTransaction holds it (for -Wthread-safety)
        int64_t checksum = 0;
        if (absl::Status s = WriteCheckpoint(*reader_, record->id, checkpoint, &checksum);
            !s.ok()) {
          return s;
        }
        checkpoint_marks_.emplace_back(record->id, checksum);
        return absl::OkStatus();
      },
      &sizes);
  if (!status.ok()) return status;
  return record;
}

}  // namespace dynamem::server
