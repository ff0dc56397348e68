// The one integer an SQL query selects from a database file, read with SQLite itself on a
// connection of its own (waiting up to 10 s for a writer's lock): for tests that check what a
// store or a daemon wrote, beside it. A query that fails is a test failure. Thread-safe.
#ifndef DYNAMEM_TESTS_TESTING_SQLITE_QUERY_H_
#define DYNAMEM_TESTS_TESTING_SQLITE_QUERY_H_

#include <sqlite3.h>

#include <cstdint>
#include <string>

#include "gtest/gtest.h"

namespace dynamem::testing {

inline int64_t QueryInt(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK) << path;
  sqlite3_busy_timeout(db, 10000);
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
  EXPECT_EQ(sqlite3_step(stmt), SQLITE_ROW) << sql;
  const int64_t value = sqlite3_column_int64(stmt, 0);
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return value;
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_SQLITE_QUERY_H_
