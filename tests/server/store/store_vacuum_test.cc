// The store gives freed pages back to the file system: the file shrinks after a session is
// deleted or its log compacted, measured in bytes on disk against the file's peak, and a file
// made without auto_vacuum=INCREMENTAL is rewritten with it at open, its rows unchanged. Rows a
// compaction left before the log's start (a crash between its batches) are nobody's.
#include <sqlite3.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/store/store.h"
#include "tests/testing/sqlite_query.h"
#include "tests/testing/test_dir.h"

namespace dynamem::server {
namespace {

// A transition of `dimension` state variables that encodes `tag`.
Transition Row(int64_t tag, int dimension) {
  Transition t;
  t.state.assign(dimension, static_cast<double>(tag));
  t.action = static_cast<int32_t>(tag % 3);
  t.reward = static_cast<double>(tag) / 7.0;
  t.next_state.assign(dimension, static_cast<double>(tag) + 0.5);
  return t;
}

int64_t Pragma(const std::string& path, const std::string& name) {
  return ::dynamem::testing::QueryInt(path, "PRAGMA " + name);
}

void Exec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK) << sql;
  sqlite3_close(db);
}

class StoreVacuumTest : public ::testing::Test {
 protected:
  static constexpr int kDimension = 8;
  static constexpr int64_t kRows = 40000;  // about 6 MB of log

  void SetUp() override {
    dir_ = dynamem::testing::TestDir("store_vacuum");
    options_.path = dir_ + "/db";
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::unique_ptr<Store> Open() {
    absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options_);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? *std::move(store) : nullptr;
  }

  // Appends rows tagged [first, first + count) to `session`, committed.
  static void Append(Store& store, int64_t session, int64_t first, int64_t count) {
    for (int64_t at = first; at < first + count; at += 1000) {
      std::vector<Transition> rows;
      for (int64_t tag = at; tag < std::min(first + count, at + 1000); ++tag) {
        rows.push_back(Row(tag, kDimension));
      }
      store.Append(session, "", 0, std::move(rows), [](absl::Status s) { EXPECT_TRUE(s.ok()); });
    }
    ASSERT_TRUE(store.Flush().ok());
  }

  // The rows of `session` from `first` on are those tagged first, first + 1, ...
  static void ExpectRows(Store& store, int64_t session, int64_t first, int64_t count) {
    int64_t next = first;
    ASSERT_TRUE(store
                    .ReadLog(session, first,
                             [&](int64_t index, const Transition& t) {
                               EXPECT_EQ(index, next);
                               EXPECT_EQ(t.state, Row(next, kDimension).state);
                               ++next;
                               return absl::OkStatus();
                             })
                    .ok());
    EXPECT_EQ(next, first + count);
  }

  // The bytes of the database file once every connection is closed (its WAL checkpointed).
  uintmax_t FileBytes() const { return std::filesystem::file_size(options_.path); }

  std::string dir_;
  StoreOptions options_;
};

TEST_F(StoreVacuumTest, ADeletedSessionsPagesGoBackToTheFileSystem) {
  int64_t big = 0, small = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    big = store->CreateSession("big", "")->id;
    small = store->CreateSession("small", "")->id;
    Append(*store, big, 0, kRows);
    Append(*store, small, 0, 100);
  }
  const uintmax_t peak = FileBytes();
  EXPECT_EQ(Pragma(options_.path, "auto_vacuum"), 2);  // INCREMENTAL
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->DeleteSession(big).ok());
    ExpectRows(*store, small, 0, 100);
  }
  const uintmax_t after = FileBytes();
  EXPECT_LT(after, peak / 10) << "peak " << peak << " bytes, after the delete " << after;
  EXPECT_EQ(Pragma(options_.path, "freelist_count"), 0);
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  ExpectRows(*store, small, 0, 100);
  EXPECT_EQ(store->GetSession(big).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(StoreVacuumTest, ACompactedLogsPagesGoBackToTheFileSystem) {
  int64_t session = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    session = store->CreateSession("capped", "")->id;
    Append(*store, session, 0, kRows);
  }
  const uintmax_t peak = FileBytes();
  constexpr int64_t kKept = 1000;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    LogStart trim;
    trim.index = kRows - kKept;
    ASSERT_TRUE(store->PutCheckpoint(session, {"agent", kRows, 0}, &trim).ok());
  }
  const uintmax_t after = FileBytes();
  EXPECT_LT(after, peak / 10) << "peak " << peak << " bytes, after the compaction " << after;
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  ExpectRows(*store, session, kRows - kKept, kKept);
  // The pages given back are taken again as the log grows.
  Append(*store, session, kRows, 100);
  ExpectRows(*store, session, kRows - kKept, kKept + 100);
  EXPECT_TRUE(store->Check()->empty());
}

TEST_F(StoreVacuumTest, AFileMadeWithoutIncrementalVacuumIsRewrittenWithItAtOpen) {
  int64_t session = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    session = store->CreateSession("old", "")->id;
    Append(*store, session, 0, kRows);
  }
  // As a file of a build without auto_vacuum was made.
  Exec(options_.path, "PRAGMA auto_vacuum=NONE; VACUUM");
  ASSERT_EQ(Pragma(options_.path, "auto_vacuum"), 0);
  const uintmax_t peak = FileBytes();
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    ExpectRows(*store, session, 0, kRows);
    EXPECT_TRUE(store->open_findings().empty());
    const int64_t other = store->CreateSession("new", "")->id;
    Append(*store, other, 0, 10);
    ASSERT_TRUE(store->DeleteSession(session).ok());
    ExpectRows(*store, other, 0, 10);
  }
  EXPECT_EQ(Pragma(options_.path, "auto_vacuum"), 2);
  EXPECT_LT(FileBytes(), peak / 10);
}

TEST_F(StoreVacuumTest, RowsLeftBeforeTheStartAreNobodysAndTheNextCompactionDeletesThem) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t session = store->CreateSession("capped", "")->id;
  Append(*store, session, 0, 20000);
  LogStart trim;
  trim.index = 12000;
  ASSERT_TRUE(store->PutCheckpoint(session, {"agent", 20000, 0}, &trim).ok());
  // As a crash between the batches that delete them leaves them: a row below the start.
  Exec(options_.path, absl::StrCat("INSERT INTO transitions SELECT session, idx - 7000, state, "
                                   "action, reward, next_state, terminal, checksum FROM ",
                                   "transitions WHERE session = ", session, " AND idx = 12000"));
  ExpectRows(*store, session, trim.index, 8000);
  absl::StatusOr<std::vector<Finding>> findings = store->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  EXPECT_TRUE(findings->empty()) << ToString(findings->front());
  trim.index = 13000;
  ASSERT_TRUE(store->PutCheckpoint(session, {"agent", 20000, 0}, &trim).ok());
  EXPECT_EQ(::dynamem::testing::QueryInt(
                options_.path, absl::StrCat("SELECT count(*) FROM transitions WHERE session = ",
                                            session, " AND idx < ", trim.index)),
            0);
  ExpectRows(*store, session, trim.index, 7000);
}

}  // namespace
}  // namespace dynamem::server
