#include "server/store/sqlite.h"

#include <algorithm>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dynamem::server::sqlite {
namespace {

absl::StatusCode CodeFor(int rc) {
  switch (rc & 0xff) {  // the primary code of an extended one
    case SQLITE_FULL:
    case SQLITE_NOMEM:
      return absl::StatusCode::kResourceExhausted;
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return absl::StatusCode::kUnavailable;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::StatusCode::kDataLoss;
    case SQLITE_TOOBIG:
      return absl::StatusCode::kInvalidArgument;
    case SQLITE_CANTOPEN:
    case SQLITE_PERM:
    case SQLITE_READONLY:
    case SQLITE_CONSTRAINT:
      return absl::StatusCode::kFailedPrecondition;
    default:
      return absl::StatusCode::kInternal;
  }
}

}  // namespace

absl::Status Error(sqlite3* db, int rc, absl::string_view what) {
  // sqlite3_errmsg describes the most recent failure of `db`; after a failed bind or a failed
  // open it may be stale or generic, so the code's own text is added when it says something else.
  const char* code_text = sqlite3_errstr(rc);
  const char* message = db != nullptr ? sqlite3_errmsg(db) : code_text;
  std::string text = absl::StrCat(what, ": ", message);
  if (absl::string_view(message) != code_text) absl::StrAppend(&text, " (", code_text, ")");
  absl::StrAppend(&text, " [sqlite code ", rc, "]");
  return absl::Status(CodeFor(rc), text);
}

absl::StatusOr<std::unique_ptr<Connection>> Connection::Open(const std::string& path,
                                                             int busy_timeout_ms) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(
      path.c_str(), &db,
      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE,
      nullptr);
  if (rc != SQLITE_OK) {
    absl::Status status = sqlite::Error(db, rc, absl::StrCat("opening ", path));
    sqlite3_close(db);  // a handle is returned even on failure
    return status;
  }
  std::unique_ptr<Connection> connection(new Connection(db, path));
  sqlite3_busy_timeout(db, busy_timeout_ms);
  return connection;
}

Connection::~Connection() {
  for (auto& [sql, stmt] : statements_) sqlite3_finalize(stmt);
  sqlite3_close(db_);
}

absl::Status Connection::Exec(const char* sql, absl::string_view what) {
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, nullptr);
  return rc == SQLITE_OK ? absl::OkStatus() : Error(rc, what);
}

absl::StatusOr<int64_t> Connection::QueryInt(const char* sql, absl::string_view what) {
  sqlite3_stmt* stmt = nullptr;
  int rc = sqlite3_prepare_v2(db_, sql, -1, &stmt, nullptr);
  if (rc != SQLITE_OK) return Error(rc, what);
  rc = sqlite3_step(stmt);
  const int64_t value = rc == SQLITE_ROW ? sqlite3_column_int64(stmt, 0) : 0;
  absl::Status status = rc == SQLITE_ROW || rc == SQLITE_DONE ? absl::OkStatus() : Error(rc, what);
  sqlite3_finalize(stmt);
  if (!status.ok()) return status;
  return value;
}

namespace {

// A blob handle closed when it goes out of scope.
struct BlobHandle {
  ~BlobHandle() { sqlite3_blob_close(blob); }
  sqlite3_blob* blob = nullptr;
};

}  // namespace

absl::Status Connection::WriteBlob(const char* table, const char* column, int64_t rowid,
                                   absl::string_view bytes) {
  const std::string what = absl::StrCat("writing ", table, ".", column, " of row ", rowid);
  BlobHandle handle;
  int rc = sqlite3_blob_open(db_, "main", table, column, rowid, /*flags=*/1, &handle.blob);
  if (rc != SQLITE_OK) return Error(rc, what);
  if (static_cast<size_t>(sqlite3_blob_bytes(handle.blob)) != bytes.size()) {
    return absl::InternalError(absl::StrCat(
        what, ": the blob holds ", sqlite3_blob_bytes(handle.blob), " bytes, not ", bytes.size()));
  }
  for (size_t at = 0; at < bytes.size(); at += kBlobChunk) {
    const size_t n = std::min(kBlobChunk, bytes.size() - at);
    rc = sqlite3_blob_write(handle.blob, bytes.data() + at, static_cast<int>(n),
                            static_cast<int>(at));
    if (rc != SQLITE_OK) return Error(rc, what);
  }
  return absl::OkStatus();
}

absl::Status Connection::ReadBlob(const char* table, const char* column, int64_t rowid,
                                  absl::FunctionRef<void(absl::string_view chunk)> chunk) {
  const std::string what = absl::StrCat("reading ", table, ".", column, " of row ", rowid);
  BlobHandle handle;
  int rc = sqlite3_blob_open(db_, "main", table, column, rowid, /*flags=*/0, &handle.blob);
  if (rc != SQLITE_OK) return Error(rc, what);
  const size_t size = static_cast<size_t>(sqlite3_blob_bytes(handle.blob));
  std::string buffer(std::min(kBlobChunk, size), '\0');
  for (size_t at = 0; at < size; at += kBlobChunk) {
    const size_t n = std::min(kBlobChunk, size - at);
    rc = sqlite3_blob_read(handle.blob, buffer.data(), static_cast<int>(n), static_cast<int>(at));
    if (rc != SQLITE_OK) return Error(rc, what);
    chunk(absl::string_view(buffer.data(), n));
  }
  return absl::OkStatus();
}

absl::StatusOr<sqlite3_stmt*> Connection::Prepare(absl::string_view sql) {
  auto it = statements_.find(sql);
  if (it != statements_.end()) return it->second;
  sqlite3_stmt* stmt = nullptr;
  const int rc = sqlite3_prepare_v3(db_, sql.data(), static_cast<int>(sql.size()),
                                    SQLITE_PREPARE_PERSISTENT, &stmt, nullptr);
  if (rc != SQLITE_OK) return Error(rc, absl::StrCat("preparing \"", sql, "\""));
  statements_.emplace(std::string(sql), stmt);
  return stmt;
}

absl::Status Connection::Transaction(bool write, absl::string_view what,
                                     absl::FunctionRef<absl::Status()> body) {
  absl::Status status = Exec(write ? "BEGIN IMMEDIATE" : "BEGIN", what);
  if (!status.ok()) return status;
  status = body();
  if (status.ok()) status = Exec("COMMIT", what);
  // After some errors (SQLITE_FULL, SQLITE_IOERR, ...) SQLite has already rolled back; only an
  // open transaction needs the ROLLBACK.
  if (!status.ok() && !sqlite3_get_autocommit(db_)) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  return status;
}

absl::StatusOr<bool> Statement::Step(absl::string_view what) {
  // The connection's errmsg does not describe a failed bind.
  if (bind_error_ != SQLITE_OK) return Error(nullptr, bind_error_, what);
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return Error(sqlite3_db_handle(stmt_), rc, what);
}

absl::Status Statement::Run(absl::string_view what) {
  absl::StatusOr<bool> row = Step(what);
  return row.ok() ? absl::OkStatus() : row.status();
}

}  // namespace dynamem::server::sqlite
