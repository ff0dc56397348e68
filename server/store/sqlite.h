// A thin RAII layer over the SQLite C API, internal to the store: a connection that caches its
// prepared statements, a scoped use of one statement, transactions, and SQLite errors as
// absl::Status values carrying sqlite3_errmsg and what was being done.
//
// Ownership: a Connection owns its sqlite3 handle and every statement it prepared; a Statement
// borrows one of them. Thread safety: thread-compatible; a Connection and its statements are used
// by one thread at a time (the Store gives each connection a thread or a mutex).
#ifndef DYNAMEM_SERVER_STORE_SQLITE_H_
#define DYNAMEM_SERVER_STORE_SQLITE_H_

#include <sqlite3.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace dynamem::server::sqlite {

// The status for SQLite result code `rc` (extended codes too): "<what>: <errmsg of db> (<code
// name>)". SQLITE_FULL and SQLITE_NOMEM are RESOURCE_EXHAUSTED, SQLITE_BUSY and SQLITE_LOCKED
// UNAVAILABLE, SQLITE_CORRUPT and SQLITE_NOTADB DATA_LOSS, SQLITE_TOOBIG INVALID_ARGUMENT,
// SQLITE_CANTOPEN, SQLITE_PERM, SQLITE_READONLY and SQLITE_CONSTRAINT FAILED_PRECONDITION, the rest
// INTERNAL. `db` may be null (the message is then sqlite3_errstr's).
absl::Status Error(sqlite3* db, int rc, absl::string_view what);

class Connection {
 public:
  // Opens (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, no SQLite mutex: the caller serializes) and
  // sets busy_timeout. Errors name `path`.
  static absl::StatusOr<std::unique_ptr<Connection>> Open(const std::string& path,
                                                          int busy_timeout_ms);
  ~Connection();  // finalizes the cached statements, then closes
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  sqlite3* db() const { return db_; }
  const std::string& path() const { return path_; }

  // Runs one or more statements that return no rows the caller needs.
  absl::Status Exec(const char* sql, absl::string_view what);
  // Runs a statement returning one integer (e.g. "PRAGMA user_version").
  absl::StatusOr<int64_t> QueryInt(const char* sql, absl::string_view what);
  // The cached prepared statement for `sql`, prepared on first use (SQLITE_PREPARE_PERSISTENT).
  absl::StatusOr<sqlite3_stmt*> Prepare(absl::string_view sql);

  // Runs `body` inside BEGIN IMMEDIATE ... COMMIT (BEGIN for reads with `write` false). A non-OK
  // from `body` or a failed COMMIT rolls back and is returned; nothing of `body` is then kept.
  absl::Status Transaction(bool write, absl::string_view what,
                           absl::FunctionRef<absl::Status()> body);

  absl::Status Error(int rc, absl::string_view what) const { return sqlite::Error(db_, rc, what); }

  // Incremental blob I/O on the blob `column` of the row `rowid` of `table` (a rowid table), a
  // chunk of at most kBlobChunk bytes at a time, so that neither SQLite nor the caller holds a
  // second copy of a large value: WriteBlob writes `bytes` into a blob of exactly their size
  // (inserted as Statement::BindZeroBlob), ReadBlob gives the blob's bytes to `chunk` in order.
  static constexpr size_t kBlobChunk = size_t{1} << 20;
  absl::Status WriteBlob(const char* table, const char* column, int64_t rowid,
                         absl::string_view bytes);
  absl::Status ReadBlob(const char* table, const char* column, int64_t rowid,
                        absl::FunctionRef<void(absl::string_view chunk)> chunk);

 private:
  Connection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}

  sqlite3* db_;
  std::string path_;
  absl::flat_hash_map<std::string, sqlite3_stmt*> statements_;
};

// One use of a prepared statement: bind, step, read columns; the statement is reset and its
// bindings cleared when the Statement goes out of scope. Text and blob bindings are not copied: the
// bytes must outlive the last Step(). A failed bind is remembered and returned by the next Step().
class Statement {
 public:
  explicit Statement(sqlite3_stmt* stmt) : stmt_(stmt) {}
  ~Statement() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Parameters are numbered from 1, as in SQLite.
  void BindInt64(int i, int64_t v) { Check(sqlite3_bind_int64(stmt_, i, v)); }
  void BindDouble(int i, double v) { Check(sqlite3_bind_double(stmt_, i, v)); }
  void BindText(int i, absl::string_view v) {
    Check(sqlite3_bind_text64(stmt_, i, static_cast<const char*>(NonNull(v.data())), v.size(),
                              SQLITE_STATIC, SQLITE_UTF8));
  }
  // A zero-length blob, never NULL, when `size` is 0.
  void BindBlob(int i, const void* data, size_t size) {
    Check(sqlite3_bind_blob64(stmt_, i, NonNull(data), size, SQLITE_STATIC));
  }
  void BindBlob(int i, absl::string_view v) { BindBlob(i, v.data(), v.size()); }
  // A blob of `size` zero bytes, which SQLite stores without building it in memory: the room
  // that Connection::WriteBlob then fills.
  void BindZeroBlob(int i, uint64_t size) { Check(sqlite3_bind_zeroblob64(stmt_, i, size)); }

  // true: a row is ready to read; false: the statement is done. `what` goes into the error.
  absl::StatusOr<bool> Step(absl::string_view what);
  // Steps a statement that returns no rows.
  absl::Status Run(absl::string_view what);

  // Columns are numbered from 0, as in SQLite.
  int64_t ColumnInt64(int i) const { return sqlite3_column_int64(stmt_, i); }
  double ColumnDouble(int i) const { return sqlite3_column_double(stmt_, i); }
  // SQLITE_INTEGER, SQLITE_FLOAT, SQLITE_TEXT, SQLITE_BLOB or SQLITE_NULL.
  int ColumnType(int i) const { return sqlite3_column_type(stmt_, i); }
  // The bytes of a text or blob column, valid until the next Step.
  absl::string_view ColumnBytes(int i) const {
    const void* data = sqlite3_column_blob(stmt_, i);
    const int size = sqlite3_column_bytes(stmt_, i);
    return data == nullptr ? absl::string_view()
                           : absl::string_view(static_cast<const char*>(data), size);
  }
  std::string ColumnString(int i) const { return std::string(ColumnBytes(i)); }

 private:
  static const void* NonNull(const void* p) { return p != nullptr ? p : ""; }
  void Check(int rc) {
    if (rc != SQLITE_OK && bind_error_ == SQLITE_OK) bind_error_ = rc;
  }

  sqlite3_stmt* stmt_;
  int bind_error_ = SQLITE_OK;
};

}  // namespace dynamem::server::sqlite

#endif  // DYNAMEM_SERVER_STORE_SQLITE_H_
