#include "server/store/schema.h"

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "server/store/record_checksum.h"
#include "server/store/row_checksum.h"

namespace dynamem::server {
namespace {

// What the file holds before anything is changed.
struct Header {
  int64_t application_id = 0;
  int64_t user_version = 0;
  int64_t objects = 0;  // entries of sqlite_schema: tables, indexes, ...
};

absl::StatusOr<Header> ReadHeader(sqlite::Connection& connection) {
  Header header;
  absl::StatusOr<int64_t> value =
      connection.QueryInt("PRAGMA application_id", "reading the application_id");
  if (!value.ok()) return value.status();
  header.application_id = *value;
  value = connection.QueryInt("PRAGMA user_version", "reading the schema version");
  if (!value.ok()) return value.status();
  header.user_version = *value;
  value = connection.QueryInt("SELECT count(*) FROM sqlite_schema", "listing the tables");
  if (!value.ok()) return value.status();
  header.objects = *value;
  return header;
}

bool IsEmpty(const Header& header) {
  return header.application_id == 0 && header.user_version == 0 && header.objects == 0;
}

absl::Status CheckHeader(const Header& header, const std::string& path) {
  if (IsEmpty(header)) return absl::OkStatus();
  if (header.application_id != kApplicationId) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, " is not a dynamem database (an SQLite file with application_id ",
                     header.application_id, " and ", header.objects, " schema objects)"));
  }
  if (header.user_version > kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        path, " has schema version ", header.user_version, ", newer than this build's ",
        kSchemaVersion, "; open it with a newer dynamemd"));
  }
  if (header.user_version < 0) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, " has an invalid schema version ", header.user_version));
  }
  return absl::OkStatus();
}

// Gives every row of the log table `table` (owner `owner_column`) its checksum: the rows of a
// version-1 file, which had none.
absl::Status FillChecksums(sqlite::Connection& connection, absl::string_view table,
                           absl::string_view owner_column) {
  struct Row {
    int64_t owner, idx, checksum;
  };
  std::vector<Row> rows;
  absl::StatusOr<sqlite3_stmt*> select = connection.Prepare(absl::StrCat(
      "SELECT ", owner_column, ", idx, state, action, reward, next_state, terminal FROM ", table));
  if (!select.ok()) return select.status();
  {
    sqlite::Statement statement(*select);
    while (true) {
      absl::StatusOr<bool> row = statement.Step("reading the log to checksum it");
      if (!row.ok()) return row.status();
      if (!*row) break;
      const int64_t idx = statement.ColumnInt64(1);
      rows.push_back({statement.ColumnInt64(0), idx,
                      RowChecksum(idx, statement.ColumnBytes(2), statement.ColumnInt64(3),
                                  statement.ColumnDouble(4), statement.ColumnBytes(5),
                                  statement.ColumnInt64(6) != 0 ? 1 : 0)});
    }
  }
  absl::StatusOr<sqlite3_stmt*> update = connection.Prepare(
      absl::StrCat("UPDATE ", table, " SET checksum = ? WHERE ", owner_column, " = ? AND idx = ?"));
  if (!update.ok()) return update.status();
  for (const Row& r : rows) {
    sqlite::Statement statement(*update);
    statement.BindInt64(1, r.checksum);
    statement.BindInt64(2, r.owner);
    statement.BindInt64(3, r.idx);
    if (absl::Status s = statement.Run("checksumming the log"); !s.ok()) return s;
  }
  return absl::OkStatus();
}

// Sets the checksum column of every row of `table` to `checksum(row)`, where `select` reads the
// rows with their key first: the integer column `key`, then the text column `text_key` if given.
template <typename Checksum>
absl::Status FillRecordChecksums(sqlite::Connection& connection, absl::string_view table,
                                 absl::string_view select, absl::string_view key,
                                 absl::string_view text_key, Checksum checksum) {
  struct Row {
    int64_t key;
    std::string text_key;
    int64_t checksum;
  };
  std::vector<Row> rows;
  absl::StatusOr<sqlite3_stmt*> read = connection.Prepare(select);
  if (!read.ok()) return read.status();
  {
    sqlite::Statement statement(*read);
    while (true) {
      absl::StatusOr<bool> row = statement.Step(absl::StrCat("reading ", table, " to checksum it"));
      if (!row.ok()) return row.status();
      if (!*row) break;
      rows.push_back({statement.ColumnInt64(0), text_key.empty() ? "" : statement.ColumnString(1),
                      checksum(statement)});
    }
  }
  absl::StatusOr<sqlite3_stmt*> update = connection.Prepare(
      absl::StrCat("UPDATE ", table, " SET checksum = ? WHERE ", key, " = ?",
                   text_key.empty() ? "" : absl::StrCat(" AND ", text_key, " = ?")));
  if (!update.ok()) return update.status();
  for (const Row& r : rows) {
    sqlite::Statement statement(*update);
    statement.BindInt64(1, r.checksum);
    statement.BindInt64(2, r.key);
    if (!text_key.empty()) statement.BindText(3, r.text_key);
    if (absl::Status s = statement.Run(absl::StrCat("checksumming ", table)); !s.ok()) return s;
  }
  return absl::OkStatus();
}

// Migration 2 -> 3: the checksums of every row other than the log's.
absl::Status AddRecordChecksums(sqlite::Connection& connection) {
  absl::Status status = connection.Exec(
      "ALTER TABLE sessions ADD COLUMN checksum INTEGER;"
      "ALTER TABLE checkpoints ADD COLUMN checksum INTEGER;"
      "ALTER TABLE snapshots ADD COLUMN checksum INTEGER;"
      "ALTER TABLE watermarks ADD COLUMN checksum INTEGER;"
      "ALTER TABLE snapshot_watermarks ADD COLUMN checksum INTEGER;"
      "CREATE TABLE generation (value INTEGER NOT NULL) STRICT;"
      "INSERT INTO generation (value) VALUES (0);",
      "adding the records' checksums and the generation");
  if (!status.ok()) return status;
  status = FillRecordChecksums(
      connection, "sessions",
      "SELECT id, name, options, created_unix_micros, log_size, coalesce(request_id, '') "
      "FROM sessions",
      "id", "", [](const sqlite::Statement& s) {
        return SessionChecksum({s.ColumnInt64(0), s.ColumnString(1), s.ColumnString(2),
                                s.ColumnInt64(3), s.ColumnInt64(4), s.ColumnString(5),
                                absl::OkStatus()});
      });
  if (!status.ok()) return status;
  status = FillRecordChecksums(
      connection, "checkpoints",
      "SELECT session, agent_state, log_size, created_unix_micros, steps, episodes, ingested "
      "FROM checkpoints",
      "session", "", [](const sqlite::Statement& s) {
        return CheckpointChecksum(s.ColumnInt64(0),
                                  {s.ColumnString(1), s.ColumnInt64(2), s.ColumnInt64(3),
                                   s.ColumnInt64(4), s.ColumnInt64(5), s.ColumnInt64(6)});
      });
  if (!status.ok()) return status;
  status = FillRecordChecksums(
      connection, "snapshots",
      "SELECT id, name, session_name, options, agent_state, log_size, created_unix_micros, "
      "coalesce(request_id, '') FROM snapshots",
      "id", "", [](const sqlite::Statement& s) {
        return SnapshotChecksum({s.ColumnInt64(0), s.ColumnString(1), s.ColumnString(2),
                                 s.ColumnString(3), s.ColumnString(4), s.ColumnInt64(5),
                                 s.ColumnInt64(6), s.ColumnString(7), SessionCounters()});
      });
  if (!status.ok()) return status;
  for (const auto& [table, owner] : {std::pair<const char*, const char*>{"watermarks", "session"},
                                     {"snapshot_watermarks", "snapshot"}}) {
    status = FillRecordChecksums(connection, table,
                                 absl::StrCat("SELECT ", owner, ", client_id, seq FROM ", table),
                                 owner, "client_id", [](const sqlite::Statement& s) {
                                   return WatermarkChecksum(s.ColumnBytes(1), s.ColumnInt64(2));
                                 });
    if (!status.ok()) return status;
  }
  return absl::OkStatus();
}

// PRAGMA auto_vacuum's value for INCREMENTAL.
constexpr int64_t kIncrementalVacuum = 2;

// Version 1: the sessions, their logs, watermarks and checkpoints, the snapshots and theirs.
absl::Status CreateVersion1(sqlite::Connection& connection) {
  // AUTOINCREMENT: ids are never reused, so an append still queued for a deleted session can
  // never land in a newer one.
  const std::string sql = absl::StrCat(
      "CREATE TABLE sessions ("
      "  id INTEGER PRIMARY KEY AUTOINCREMENT,"
      "  name TEXT NOT NULL UNIQUE,"
      "  options BLOB NOT NULL,"
      "  created_unix_micros INTEGER NOT NULL,"
      "  log_size INTEGER NOT NULL) STRICT;",
      LogTableSql("transitions", "session"), ";",
      "CREATE TABLE watermarks ("
      "  session INTEGER NOT NULL,"
      "  client_id TEXT NOT NULL,"
      "  seq INTEGER NOT NULL,"
      "  PRIMARY KEY (session, client_id)) STRICT, WITHOUT ROWID;"
      "CREATE TABLE checkpoints ("
      "  session INTEGER PRIMARY KEY,"
      "  agent_state BLOB NOT NULL,"
      "  log_size INTEGER NOT NULL,"
      "  created_unix_micros INTEGER NOT NULL) STRICT;"
      "CREATE TABLE snapshots ("
      "  id INTEGER PRIMARY KEY AUTOINCREMENT,"
      "  name TEXT NOT NULL UNIQUE,"
      "  session_name TEXT NOT NULL,"
      "  options BLOB NOT NULL,"
      "  agent_state BLOB NOT NULL,"
      "  log_size INTEGER NOT NULL,"
      "  created_unix_micros INTEGER NOT NULL) STRICT;",
      LogTableSql("snapshot_transitions", "snapshot"), ";");
  return connection.Exec(sql.c_str(), "creating schema version 1");
}

// Version 2: a checksum per log row (filled in), the checkpoints' counters, the snapshots'
// watermarks, and the request ids of sessions and snapshots.
absl::Status MigrateToVersion2(sqlite::Connection& connection) {
  absl::Status status = connection.Exec(
      "ALTER TABLE transitions ADD COLUMN checksum INTEGER;"
      "ALTER TABLE snapshot_transitions ADD COLUMN checksum INTEGER;",
      "adding the log's checksums");
  if (status.ok()) status = FillChecksums(connection, "transitions", "session");
  if (status.ok()) status = FillChecksums(connection, "snapshot_transitions", "snapshot");
  if (!status.ok()) return status;
  return connection.Exec(
      "ALTER TABLE checkpoints ADD COLUMN steps INTEGER NOT NULL DEFAULT 0;"
      "ALTER TABLE checkpoints ADD COLUMN episodes INTEGER NOT NULL DEFAULT 0;"
      "ALTER TABLE checkpoints ADD COLUMN ingested INTEGER NOT NULL DEFAULT 0;"
      "CREATE TABLE snapshot_watermarks ("
      "  snapshot INTEGER NOT NULL,"
      "  client_id TEXT NOT NULL,"
      "  seq INTEGER NOT NULL,"
      "  PRIMARY KEY (snapshot, client_id)) STRICT, WITHOUT ROWID;"
      "ALTER TABLE sessions ADD COLUMN request_id TEXT;"
      "CREATE UNIQUE INDEX sessions_by_request_id ON sessions (request_id) "
      "  WHERE request_id IS NOT NULL;"
      "ALTER TABLE snapshots ADD COLUMN request_id TEXT;"
      "CREATE UNIQUE INDEX snapshots_by_request_id ON snapshots (request_id) "
      "  WHERE request_id IS NOT NULL;",
      "migrating to schema version 2");
}

// Migration v -> v + 1 for v = 0, 1, ...: version 0 is the empty file.
absl::Status Migrate(sqlite::Connection& connection, int64_t from) {
  switch (from) {
    case 0:
      return CreateVersion1(connection);
    case 1:
      return MigrateToVersion2(connection);
    case 2:
      return AddRecordChecksums(connection);
    case 3:
      // `prelude` holds the rest of a LogStart (store.cc encodes it).
      return connection.Exec(
          "CREATE TABLE log_starts ("
          "  session INTEGER PRIMARY KEY,"
          "  start INTEGER NOT NULL,"
          "  prelude BLOB NOT NULL,"
          "  checksum INTEGER NOT NULL) STRICT;"
          "CREATE TABLE snapshot_log_starts ("
          "  snapshot INTEGER PRIMARY KEY,"
          "  start INTEGER NOT NULL,"
          "  prelude BLOB NOT NULL,"
          "  checksum INTEGER NOT NULL) STRICT;",
          "adding the log starts");
    case 4:
      // The counters first, so that the agent state, moved to the end, stays the last column.
      return connection.Exec(
          "ALTER TABLE snapshots ADD COLUMN steps INTEGER NOT NULL DEFAULT 0;"
          "ALTER TABLE snapshots ADD COLUMN episodes INTEGER NOT NULL DEFAULT 0;"
          "ALTER TABLE snapshots ADD COLUMN ingested INTEGER NOT NULL DEFAULT 0;"
          "ALTER TABLE checkpoints ADD COLUMN agent_state_last BLOB NOT NULL DEFAULT x'';"
          "UPDATE checkpoints SET agent_state_last = agent_state;"
          "ALTER TABLE checkpoints DROP COLUMN agent_state;"
          "ALTER TABLE checkpoints RENAME COLUMN agent_state_last TO agent_state;"
          "ALTER TABLE snapshots ADD COLUMN agent_state_last BLOB NOT NULL DEFAULT x'';"
          "UPDATE snapshots SET agent_state_last = agent_state;"
          "ALTER TABLE snapshots DROP COLUMN agent_state;"
          "ALTER TABLE snapshots RENAME COLUMN agent_state_last TO agent_state;",
          "moving the agent states last, adding the snapshots' counters");
    case 5: {
      const std::string sql = absl::StrCat(LogTableSql("import_staging", "import"),
                                           "; ALTER TABLE import_staging ADD COLUMN checksum "
                                           "INTEGER;");
      return connection.Exec(sql.c_str(), "adding the import staging table");
    }
    default:
      return absl::InternalError(absl::StrCat("no migration from schema version ", from));
  }
}

// Makes a file of auto_vacuum NONE (made without it) one of auto_vacuum INCREMENTAL, so that
// the store can give its free pages back (Store::ReclaimFreePages). Only a VACUUM changes the
// mode of a file that has tables: it writes the whole file again, through the WAL, once.
absl::Status IncrementalVacuum(sqlite::Connection& connection) {
  absl::StatusOr<int64_t> mode = connection.QueryInt("PRAGMA auto_vacuum", "reading auto_vacuum");
  if (!mode.ok()) return mode.status();
  if (*mode == kIncrementalVacuum) return absl::OkStatus();
  return connection.Exec("PRAGMA auto_vacuum=INCREMENTAL; VACUUM",
                         "rewriting the file with auto_vacuum=INCREMENTAL");
}

absl::Status InPath(absl::Status status, const std::string& path) {
  if (status.ok()) return status;
  // A file that SQLite cannot read as a database at all.
  if (status.code() == absl::StatusCode::kDataLoss) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, " is not a dynamem database: ", status.message()));
  }
  return absl::Status(status.code(), absl::StrCat(path, ": ", status.message()));
}

}  // namespace

std::string LogTableSql(absl::string_view table, absl::string_view owner_column) {
  return absl::StrCat("CREATE TABLE ", table, " (", owner_column,
                      " INTEGER NOT NULL,"
                      "  idx INTEGER NOT NULL,"
                      "  state BLOB NOT NULL,"
                      "  action INTEGER NOT NULL,"
                      "  reward ANY NOT NULL,"
                      "  next_state BLOB NOT NULL,"
                      "  terminal INTEGER NOT NULL,"
                      "  PRIMARY KEY (",
                      owner_column, ", idx)) STRICT, WITHOUT ROWID");
}

absl::Status CheckAndMigrate(sqlite::Connection& connection) {
  const std::string& path = connection.path();
  // Checked before anything is written, so that another application's file is left as it was.
  absl::StatusOr<Header> header = ReadHeader(connection);
  if (!header.ok()) return InPath(header.status(), path);
  absl::Status status = CheckHeader(*header, path);
  if (!status.ok()) return status;
  // Before the first table, or it takes a VACUUM (IncrementalVacuum).
  if (IsEmpty(*header)) {
    status = connection.Exec("PRAGMA auto_vacuum=INCREMENTAL", "setting auto_vacuum");
    if (!status.ok()) return InPath(status, path);
  }
  status = connection.Exec("PRAGMA journal_mode=WAL", "switching to WAL");
  if (!status.ok()) return InPath(status, path);

  status = connection.Transaction(/*write=*/true, "migrating the schema", [&]() -> absl::Status {
    // Again under the write lock: another process may have created the schema meanwhile.
    absl::StatusOr<Header> locked = ReadHeader(connection);
    if (!locked.ok()) return locked.status();
    absl::Status checked = CheckHeader(*locked, path);
    if (!checked.ok()) return checked;
    if (locked->user_version == kSchemaVersion) return absl::OkStatus();
    for (int64_t version = locked->user_version; version < kSchemaVersion; ++version) {
      absl::Status migrated = Migrate(connection, version);
      if (!migrated.ok()) return migrated;
    }
    return connection.Exec(absl::StrCat("PRAGMA application_id=", kApplicationId,
                                        "; PRAGMA user_version=", kSchemaVersion)
                               .c_str(),
                           "setting the schema version");
  });
  if (status.ok()) status = IncrementalVacuum(connection);
  return status.code() == absl::StatusCode::kFailedPrecondition ? status : InPath(status, path);
}

}  // namespace dynamem::server
