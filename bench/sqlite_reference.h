// The benchmarks' plain-SQLite reference for the store's durable appends: the same rows inserted
// into the store's own log table (schema.h) with one prepared statement, 1000 rows per
// transaction, WAL. Header-only, for bench/ programs; every failure prints and exits (a
// benchmark has nothing to recover). Not thread-safe: one call at a time per file.
#ifndef DYNAMEM_BENCH_SQLITE_REFERENCE_H_
#define DYNAMEM_BENCH_SQLITE_REFERENCE_H_

#include <sqlite3.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "server/store/double_blob.h"
#include "server/store/schema.h"
#include "server/store/store.h"

namespace dynamem::server::bench {

inline void ReferenceDie(const std::string& what) {
  std::fprintf(stderr, "sqlite reference: %s\n", what.c_str());
  std::exit(1);
}

inline void ReferenceExec(sqlite3* db, const std::string& sql) {
  char* error = nullptr;
  if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    ReferenceDie(absl::StrCat(sql, ": ", error ? error : "?"));
  }
}

// The file in WAL mode with synchronous=NORMAL, or FULL when `full`.
inline sqlite3* ReferenceOpen(const std::string& path, bool full = false) {
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) ReferenceDie(absl::StrCat("open ", path));
  ReferenceExec(db, full ? "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL"
                         : "PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL");
  return db;
}

// Rows per second of inserting `rows` (1000 per transaction) into a fresh `transitions` table at
// `path` (removed first): the store's own definition, or the same with a rowid.
inline double ReferenceInsert(const std::string& path, const std::vector<Transition>& rows,
                              bool rowid, bool full = false) {
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
  sqlite3* db = ReferenceOpen(path, full);
  std::string table = LogTableSql("transitions", "session");
  if (rowid) table = absl::StrReplaceAll(table, {{", WITHOUT ROWID", ""}});
  ReferenceExec(db, table);
  sqlite3_stmt* insert = nullptr;
  sqlite3_prepare_v2(db,
                     "INSERT INTO transitions (session, idx, state, action, reward, next_state, "
                     "terminal) VALUES (1, ?, ?, ?, ?, ?, ?)",
                     -1, &insert, nullptr);
  const auto start = std::chrono::steady_clock::now();
  for (size_t i = 0; i < rows.size(); ++i) {
    if (i % 1000 == 0) ReferenceExec(db, "BEGIN");
    const Transition& t = rows[i];
    const DoubleBlob state(t.state), next_state(t.next_state);
    sqlite3_bind_int64(insert, 1, static_cast<int64_t>(i));
    sqlite3_bind_blob(insert, 2, state.data(), static_cast<int>(state.size()), SQLITE_STATIC);
    sqlite3_bind_int(insert, 3, t.action);
    sqlite3_bind_double(insert, 4, t.reward);
    sqlite3_bind_blob(insert, 5, next_state.data(), static_cast<int>(next_state.size()),
                      SQLITE_STATIC);
    sqlite3_bind_int(insert, 6, t.terminal);
    if (sqlite3_step(insert) != SQLITE_DONE) ReferenceDie(sqlite3_errmsg(db));
    sqlite3_reset(insert);
    if (i % 1000 == 999 || i + 1 == rows.size()) ReferenceExec(db, "COMMIT");
  }
  const double rate =
      rows.size() / std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  sqlite3_finalize(insert);
  sqlite3_close(db);
  return rate;
}

}  // namespace dynamem::server::bench

#endif  // DYNAMEM_BENCH_SQLITE_REFERENCE_H_
