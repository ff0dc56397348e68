// The store's SQLite schema and its versions: what the tables are, and the check-and-migrate step
// every Store::Open runs. Internal to the store (the benchmark borrows the log table's definition).
// Pure functions over a borrowed Connection; thread-compatible.
#ifndef DYNAMEM_SERVER_STORE_SCHEMA_H_
#define DYNAMEM_SERVER_STORE_SCHEMA_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "server/store/sqlite.h"

namespace dynamem::server {

// PRAGMA user_version of the schema this build writes. Version history:
//   1: sessions, transitions, watermarks, checkpoints, snapshots, snapshot_transitions.
//   2: the session's counters in its checkpoint; snapshot_watermarks; the request_id of the
//      call that created a session (or restored it) or a snapshot; a checksum per log row
//      (row_checksum.h), filled in for the rows of a version-1 file.
//   3: a checksum per session, checkpoint, snapshot and watermark row (record_checksum.h),
//      filled in for the rows of a version-2 file; the table generation, one row counting the
//      transactions committed (log_marks.h).
//   4: log_starts and snapshot_log_starts, the start of a compacted log (Store::PutCheckpoint's
//      trim), one checksummed row per log that has one.
//   5: the session's counters in its snapshots (0 in a snapshot of a version-4 file); the agent
//      state the last column of checkpoints and snapshots, so that SQLite stores a zero-filled
//      one of its size without building the row in memory and the store then writes it in
//      place (Connection::WriteBlob): a large agent state is not copied on its way to the disk.
//   6: import_staging, an import's rows as they arrive (Store::Stage), the log table's layout
//      keyed by the import.
inline constexpr int64_t kSchemaVersion = 6;
// PRAGMA application_id of every dynamem database ("dynm"): how a dynamem file is told from
// another application's SQLite file.
inline constexpr int64_t kApplicationId = 0x64796e6d;

// CREATE TABLE for a log of transitions keyed by (`owner_column`, idx): the layout of
// `transitions` (owner `session`) and of `snapshot_transitions` (owner `snapshot`). States are
// DoubleBlobs; the reward column is ANY because a REAL column would store -0.0 as the integer 0.
// Part of schema version 1: changing it needs a new version and a migration.
std::string LogTableSql(absl::string_view table, absl::string_view owner_column);

// Makes the database of `connection` a dynamem database of kSchemaVersion in one transaction:
// creates the schema in an empty file, migrates an older version, leaves a current one alone.
// A file is made with auto_vacuum=INCREMENTAL; one made without it is rewritten with it once, by
// a VACUUM after the migration (it takes the time of writing the whole file twice and,
// meanwhile, a temporary copy and a WAL each as large as the file).
// FAILED_PRECONDITION, naming the path, for a file that is not a dynamem database (not SQLite, or
// another application's tables) or whose schema is newer than this build's.
absl::Status CheckAndMigrate(sqlite::Connection& connection);

}  // namespace dynamem::server

#endif  // DYNAMEM_SERVER_STORE_SCHEMA_H_
