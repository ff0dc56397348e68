// The store against its contract, on real files: round trips that must be bit-exact, group
// commit under concurrent appenders, reopening, snapshots and restores, refusal of foreign and
// newer files, a disk that fills up (FaultVfs) and a process that dies right after an ack.
// Nothing here waits for a clock: Flush, the destructor and callbacks order everything.
#include "server/store/store.h"

#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/store/schema.h"
#include "tests/server/store/store_fault_vfs.h"

namespace dynamem::server {
namespace {

using ::dynamem::server::testing::FaultVfs;
using ::dynamem::server::testing::ScopedDiskFull;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Pair;

// ---- Helpers ----

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

bool SameTransition(const Transition& a, const Transition& b) {
  return SameBits(a.state, b.state) && a.action == b.action && SameBits(a.reward, b.reward) &&
         SameBits(a.next_state, b.next_state) && a.terminal == b.terminal && a.ending == b.ending;
}

// A transition that encodes `tag` (and is different for every tag).
Transition Row(double tag) {
  Transition t;
  t.state = {tag, -tag};
  t.action = static_cast<int32_t>(std::fmod(tag, 3.0));
  t.reward = tag / 7.0;
  t.next_state = {tag + 0.5, tag * 1e-3};
  t.terminal = std::fmod(tag, 5.0) == 0;
  return t;
}

std::vector<Transition> Rows(double first_tag, int n) {
  std::vector<Transition> rows;
  for (int i = 0; i < n; ++i) rows.push_back(Row(first_tag + i));
  return rows;
}

absl::StatusOr<std::vector<Transition>> ReadAll(Store& store, int64_t session, int64_t first = 0) {
  std::vector<Transition> rows;
  int64_t expected = first;
  absl::Status status = store.ReadLog(session, first, [&](int64_t index, const Transition& t) {
    if (index != expected++) return absl::InternalError(absl::StrCat("index ", index));
    rows.push_back(t);
    return absl::OkStatus();
  });
  if (!status.ok()) return status;
  return rows;
}

absl::StatusOr<std::vector<Transition>> ReadSnapshot(Store& store, absl::string_view name) {
  std::vector<Transition> rows;
  absl::Status status = store.ReadSnapshotLog(name, [&](int64_t index, const Transition& t) {
    if (index != static_cast<int64_t>(rows.size())) return absl::InternalError("index");
    rows.push_back(t);
    return absl::OkStatus();
  });
  if (!status.ok()) return status;
  return rows;
}

void ExpectSameRows(const std::vector<Transition>& actual,
                    const std::vector<Transition>& expected) {
  ASSERT_EQ(actual.size(), expected.size());
  for (size_t i = 0; i < actual.size(); ++i) {
    EXPECT_TRUE(SameTransition(actual[i], expected[i])) << "row " << i;
  }
}

// Appends and waits (Flush runs the done first); returns the append's own status.
absl::Status AppendNow(Store& store, int64_t session, std::string client, int64_t seq,
                       std::vector<Transition> rows) {
  absl::Status result = absl::UnknownError("done not called");
  store.Append(session, std::move(client), seq, std::move(rows),
               [&](absl::Status s) { result = std::move(s); });
  store.Flush().IgnoreError();
  return result;
}

// Direct SQL on the store's file, to inspect or damage it.
class RawDb {
 public:
  explicit RawDb(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db_), SQLITE_OK);
    sqlite3_busy_timeout(db_, 10000);
  }
  ~RawDb() { sqlite3_close(db_); }

  void Exec(const std::string& sql) {
    char* error = nullptr;
    EXPECT_EQ(sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
        << sql << ": " << (error ? error : "");
    sqlite3_free(error);
  }
  int64_t Int(const std::string& sql) {
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
    EXPECT_EQ(sqlite3_step(stmt), SQLITE_ROW) << sql;
    const int64_t value = sqlite3_column_int64(stmt, 0);
    sqlite3_finalize(stmt);
    return value;
  }
  std::string Bytes(const std::string& sql) {
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
    EXPECT_EQ(sqlite3_step(stmt), SQLITE_ROW) << sql;
    const char* data = static_cast<const char*>(sqlite3_column_blob(stmt, 0));
    std::string value(data ? data : "", sqlite3_column_bytes(stmt, 0));
    sqlite3_finalize(stmt);
    return value;
  }

 private:
  sqlite3* db_ = nullptr;
};

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string dir = ::testing::TempDir() + "store_test_XXXXXX";
    ASSERT_NE(mkdtemp(dir.data()), nullptr);
    dir_ = dir;
    options_.path = dir_ + "/dynamem.db";
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::unique_ptr<Store> Open() { return Open(options_); }
  std::unique_ptr<Store> Open(const StoreOptions& options) {
    absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options);
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? std::move(*store) : nullptr;
  }

  std::string dir_;
  StoreOptions options_;
};

// ---- Options ----

TEST(StoreOptionsTest, ValidateNamesTheField) {
  StoreOptions options;
  EXPECT_THAT(options.Validate().message(), HasSubstr("StoreOptions.path"));
  options.path = ":memory:";
  EXPECT_THAT(options.Validate().message(), HasSubstr("StoreOptions.path"));
  options.path = "/tmp/x.db";
  EXPECT_TRUE(options.Validate().ok());
  options.commit_delay = absl::Milliseconds(-1);
  EXPECT_THAT(options.Validate().message(), HasSubstr("StoreOptions.commit_delay"));
  options.commit_delay = absl::ZeroDuration();
  options.max_group_rows = 0;
  EXPECT_THAT(options.Validate().message(), HasSubstr("StoreOptions.max_group_rows"));
  options.max_group_rows = 100;
  options.max_queued_rows = 99;
  EXPECT_THAT(options.Validate().message(), HasSubstr("StoreOptions.max_queued_rows"));
  EXPECT_EQ(Store::Open(options).status().code(), absl::StatusCode::kInvalidArgument);
}

// ---- Round trips ----

TEST_F(StoreTest, SessionIdsAreRandomSoThatTwoDatabasesDoNotShareThem) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  StoreOptions other = options_;
  other.path = dir_ + "/other.db";
  absl::StatusOr<std::unique_ptr<Store>> second = Store::Open(other);
  ASSERT_TRUE(second.ok()) << second.status();
  absl::StatusOr<SessionRecord> a = store->CreateSession("robot", "");
  absl::StatusOr<SessionRecord> b = (*second)->CreateSession("robot", "");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(a->id, 0);
  EXPECT_GT(b->id, 0);
  EXPECT_NE(a->id, b->id);
}

TEST_F(StoreTest, SessionsRoundTrip) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const std::string options("opaque\0bytes\xff", 13);
  absl::StatusOr<SessionRecord> a = store->CreateSession("pendulum", options);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->name, "pendulum");
  EXPECT_EQ(a->options, options);
  EXPECT_EQ(a->log_size, 0);
  EXPECT_GT(a->created_unix_micros, 0);
  absl::StatusOr<SessionRecord> b = store->CreateSession("arm", "");
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_NE(a->id, b->id);

  EXPECT_EQ(store->CreateSession("pendulum", "x").status().code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(store->CreateSession("", "x").status().code(), absl::StatusCode::kInvalidArgument);

  absl::StatusOr<SessionRecord> got = store->GetSession(a->id);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->name, "pendulum");
  EXPECT_EQ(got->options, options);
  EXPECT_EQ(got->created_unix_micros, a->created_unix_micros);
  EXPECT_EQ(store->GetSession(12345).status().code(), absl::StatusCode::kNotFound);

  absl::StatusOr<std::vector<SessionRecord>> all = store->ListSessions();
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].name, "arm");
  EXPECT_EQ((*all)[0].options, "");
  EXPECT_EQ((*all)[1].name, "pendulum");
}

TEST_F(StoreTest, LogRoundTripIsBitExact) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("exact", "")->id;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const double denormal = std::numeric_limits<double>::denorm_min();
  std::vector<Transition> rows(4);
  rows[0] = {{-0.0, 0.0, denormal, -denormal}, -7, -0.0, {1e308, -1e308}, true};
  rows[1] = {{std::numeric_limits<double>::max(), std::numeric_limits<double>::min(), 1.0 / 3},
             std::numeric_limits<int32_t>::min(),
             denormal,
             {kInf, -kInf, 0.1},
             false};
  rows[2] = {{}, std::numeric_limits<int32_t>::max(), 1e308, {}, false};  // empty states
  rows[3].state.assign(50, -0.0);
  rows[3].next_state.assign(50, 2.5e-310);
  ASSERT_TRUE(AppendNow(*store, s, "c", 1, rows).ok());

  absl::StatusOr<std::vector<Transition>> read = ReadAll(*store, s);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSameRows(*read, rows);
  EXPECT_TRUE(std::signbit(read->at(0).reward));
  EXPECT_EQ(store->GetSession(s)->log_size, 4);

  // From an index on, and early stop.
  read = ReadAll(*store, s, 2);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSameRows(*read, {rows[2], rows[3]});
  read = ReadAll(*store, s, 4);
  ASSERT_TRUE(read.ok());
  EXPECT_TRUE(read->empty());
  int calls = 0;
  EXPECT_EQ(store
                ->ReadLog(s, 0,
                          [&](int64_t, const Transition&) {
                            ++calls;
                            return absl::CancelledError("enough");
                          })
                .code(),
            absl::StatusCode::kCancelled);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(
      store->ReadLog(s, -1, [](int64_t, const Transition&) { return absl::OkStatus(); }).code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadAll(*store, 999).status().code(), absl::StatusCode::kNotFound);

  // On disk: little-endian IEEE doubles, 8 bytes each.
  RawDb raw(options_.path);
  const std::string blob =
      raw.Bytes(absl::StrCat("SELECT state FROM transitions WHERE session = ", s, " AND idx = 0"));
  ASSERT_EQ(blob.size(), 32u);
  EXPECT_EQ(blob.substr(0, 8), std::string("\0\0\0\0\0\0\0\x80", 8));   // -0.0
  EXPECT_EQ(blob.substr(16, 8), std::string("\x01\0\0\0\0\0\0\0", 8));  // denorm_min
}

TEST_F(StoreTest, WatermarksRiseWithTheirRowsAndNeverFall) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("w", "")->id;
  EXPECT_TRUE(AppendNow(*store, s, "robot-a", 5, Rows(0, 3)).ok());
  EXPECT_TRUE(AppendNow(*store, s, "robot-a", 3, Rows(3, 1)).ok());  // lower: rows kept, mark not
  EXPECT_TRUE(AppendNow(*store, s, "robot-b", 1, {}).ok());          // a watermark alone
  EXPECT_TRUE(AppendNow(*store, s, "", 99, Rows(4, 2)).ok());        // no client: no watermark
  absl::StatusOr<std::vector<std::pair<std::string, int64_t>>> marks = store->Watermarks(s);
  ASSERT_TRUE(marks.ok()) << marks.status();
  EXPECT_THAT(*marks, ElementsAre(Pair("robot-a", 5), Pair("robot-b", 1)));
  EXPECT_EQ(store->GetSession(s)->log_size, 6);
  EXPECT_EQ(store->Watermarks(777).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(StoreTest, CheckpointRoundTrip) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("c", "")->id;
  EXPECT_EQ(store->GetCheckpoint(s).status().code(), absl::StatusCode::kNotFound);
  // PutCheckpoint flushes first: the appended rows count as durable for its log_size.
  store->Append(s, "x", 1, Rows(0, 4), nullptr);
  const std::string agent("\0agent\xfe", 7);
  ASSERT_TRUE(store->PutCheckpoint(s, {agent, 4, 0}).ok());
  absl::StatusOr<CheckpointRecord> got = store->GetCheckpoint(s);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->agent_state, agent);
  EXPECT_EQ(got->log_size, 4);
  EXPECT_GT(got->created_unix_micros, 0);

  ASSERT_TRUE(store->PutCheckpoint(s, {"second", 2, 1234}).ok());  // replaces
  got = store->GetCheckpoint(s);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->agent_state, "second");
  EXPECT_EQ(got->log_size, 2);
  EXPECT_EQ(got->created_unix_micros, 1234);

  EXPECT_EQ(store->PutCheckpoint(s, {"too far", 5, 0}).code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(store->PutCheckpoint(s, {"negative", -1, 0}).code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(store->PutCheckpoint(424242, {"", 0, 0}).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->GetCheckpoint(424242).status().code(), absl::StatusCode::kNotFound);
}

// ---- Group commit ----

// Many threads append to several sessions at once; every done runs once, OK, the counts add up,
// and each thread's rows of a session are in its Append order. Run with big groups that linger
// and with tiny groups (max_group_rows 7, no delay) that split the queue.
TEST_F(StoreTest, ConcurrentAppendsKeepTheirOrder) {
  constexpr int kThreads = 8, kSessions = 3, kAppendsPerSession = 40;
  for (const auto& [delay, group_rows] : {std::make_pair(absl::Milliseconds(2), size_t{50000}),
                                          std::make_pair(absl::ZeroDuration(), size_t{7})}) {
    SCOPED_TRACE(absl::StrCat("max_group_rows ", group_rows));
    StoreOptions options = options_;
    options.path = absl::StrCat(dir_, "/concurrent_", group_rows, ".db");
    options.commit_delay = delay;
    options.max_group_rows = group_rows;
    std::unique_ptr<Store> store = Open(options);
    ASSERT_NE(store, nullptr);
    std::vector<int64_t> sessions;
    for (int i = 0; i < kSessions; ++i) {
      sessions.push_back(store->CreateSession(absl::StrCat("s", i), "")->id);
    }
    std::vector<std::atomic<int>> calls(kThreads * kSessions * kAppendsPerSession);
    std::atomic<int> failures{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        for (int k = 0; k < kAppendsPerSession; ++k) {
          for (int i = 0; i < kSessions; ++i) {
            // Row tag: thread * 1e6 + k * 100 + j, with 1 + (k + t) % 5 rows per append.
            const int n = 1 + (k + t) % 5;
            const int call = (t * kSessions + i) * kAppendsPerSession + k;
            store->Append(sessions[i], absl::StrCat("thread", t), k, Rows(t * 1e6 + k * 100, n),
                          [&, call](absl::Status s) {
                            calls[call].fetch_add(1);
                            if (!s.ok()) failures.fetch_add(1);
                          });
          }
        }
      });
    }
    for (std::thread& thread : threads) thread.join();
    ASSERT_TRUE(store->Flush().ok());
    EXPECT_EQ(failures.load(), 0);
    for (size_t c = 0; c < calls.size(); ++c) ASSERT_EQ(calls[c].load(), 1) << "append " << c;

    int64_t rows_per_session = 0;
    for (int t = 0; t < kThreads; ++t) {
      for (int k = 0; k < kAppendsPerSession; ++k) rows_per_session += 1 + (k + t) % 5;
    }
    for (int64_t s : sessions) {
      absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, s);
      ASSERT_TRUE(log.ok()) << log.status();
      ASSERT_EQ(static_cast<int64_t>(log->size()), rows_per_session);
      EXPECT_EQ(store->GetSession(s)->log_size, rows_per_session);
      // Per thread, the tags must come exactly in the order appended.
      std::vector<std::vector<double>> tags(kThreads);
      for (const Transition& row : *log) {
        const int t = static_cast<int>(row.state[0] / 1e6);
        tags[t].push_back(row.state[0]);
      }
      for (int t = 0; t < kThreads; ++t) {
        std::vector<double> expected;
        for (int k = 0; k < kAppendsPerSession; ++k) {
          for (int j = 0; j < 1 + (k + t) % 5; ++j) expected.push_back(t * 1e6 + k * 100 + j);
        }
        EXPECT_EQ(tags[t], expected) << "thread " << t;
      }
      absl::StatusOr<std::vector<std::pair<std::string, int64_t>>> marks = store->Watermarks(s);
      ASSERT_TRUE(marks.ok());
      ASSERT_EQ(marks->size(), static_cast<size_t>(kThreads));
      for (const auto& [client, seq] : *marks) EXPECT_EQ(seq, kAppendsPerSession - 1) << client;
    }
  }
}

// An append to an unknown session, or with a NaN reward (which SQLite cannot store), fails
// without failing its group: the other sessions' appends commit, and its own session's later
// ones are refused.
TEST_F(StoreTest, AnAppendThatCannotBeStoredFailsWithoutItsGroup) {
  options_.commit_delay = absl::Hours(1);  // one group: Flush commits it
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("known", "")->id;
  std::vector<absl::Status> statuses(4, absl::UnknownError("not called"));
  std::vector<Transition> nan_rows = Rows(10, 3);
  nan_rows[1].reward = std::numeric_limits<double>::quiet_NaN();
  store->Append(s, "a", 1, Rows(0, 2), [&](absl::Status st) { statuses[0] = st; });
  store->Append(s + 1000, "a", 1, Rows(2, 2), [&](absl::Status st) { statuses[1] = st; });
  store->Append(s, "b", 7, nan_rows, [&](absl::Status st) { statuses[2] = st; });
  store->Append(s, "a", 2, Rows(4, 2), [&](absl::Status st) { statuses[3] = st; });
  EXPECT_EQ(store->Flush().code(), absl::StatusCode::kNotFound);  // the first failure
  EXPECT_TRUE(statuses[0].ok()) << statuses[0];
  EXPECT_EQ(statuses[1].code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(statuses[1].message(), HasSubstr(absl::StrCat("session ", s + 1000)));
  EXPECT_EQ(statuses[2].code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(statuses[2].message(), HasSubstr("row 1"));
  // The session's later append is refused: its rows would land after the lost ones.
  EXPECT_EQ(statuses[3].code(), absl::StatusCode::kFailedPrecondition) << statuses[3];
  EXPECT_THAT(statuses[3].message(), HasSubstr("row 1"));
  EXPECT_THAT(*store->Watermarks(s), ElementsAre(Pair("a", 1)));  // none for "b"
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, s);
  ASSERT_TRUE(log.ok());
  ExpectSameRows(*log, Rows(0, 2));
}

// The destructor commits what waits, even with an hour of commit_delay; a new Store on the file
// finds everything that was acked.
TEST_F(StoreTest, ReopenFindsEverythingAcked) {
  options_.commit_delay = absl::Hours(1);
  int64_t s = 0;
  std::atomic<int> acked{0};
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("durable", "opts")->id;
    for (int b = 0; b < 20; ++b) {
      store->Append(s, "robot", b, Rows(b * 10, 10), [&](absl::Status st) {
        if (st.ok()) acked.fetch_add(1);
      });
    }
    ASSERT_TRUE(store->Flush().ok());  // does not wait the hour
    ASSERT_TRUE(store->PutCheckpoint(s, {"agent", 200, 0}).ok());
    ASSERT_TRUE(store->CreateSnapshot("snap", s, "opts", "agent", 100).ok());
    for (int b = 20; b < 30; ++b) {
      store->Append(s, "robot", b, Rows(b * 10, 10), [&](absl::Status st) {
        if (st.ok()) acked.fetch_add(1);
      });
    }
  }  // ~Store commits batches 20..29
  EXPECT_EQ(acked.load(), 30);

  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<SessionRecord> session = store->GetSession(s);
  ASSERT_TRUE(session.ok()) << session.status();
  EXPECT_EQ(session->name, "durable");
  EXPECT_EQ(session->options, "opts");
  EXPECT_EQ(session->log_size, 300);
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, s);
  ASSERT_TRUE(log.ok()) << log.status();
  ExpectSameRows(*log, Rows(0, 300));
  EXPECT_THAT(*store->Watermarks(s), ElementsAre(Pair("robot", 29)));
  EXPECT_EQ(store->GetCheckpoint(s)->agent_state, "agent");
  absl::StatusOr<std::vector<Transition>> snapshot = ReadSnapshot(*store, "snap");
  ASSERT_TRUE(snapshot.ok()) << snapshot.status();
  ExpectSameRows(*snapshot, Rows(0, 100));
  // New appends continue the log.
  ASSERT_TRUE(AppendNow(*store, s, "robot", 30, Rows(300, 1)).ok());
  EXPECT_EQ(store->GetSession(s)->log_size, 301);
}

// ---- Deletion ----

TEST_F(StoreTest, DeleteSessionLeavesOtherSessionsAndSnapshots) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t a = store->CreateSession("a", "oa")->id;
  const int64_t b = store->CreateSession("b", "ob")->id;
  ASSERT_TRUE(AppendNow(*store, a, "ca", 1, Rows(0, 5)).ok());
  ASSERT_TRUE(AppendNow(*store, b, "cb", 1, Rows(100, 3)).ok());
  ASSERT_TRUE(store->PutCheckpoint(a, {"agent a", 5, 0}).ok());
  ASSERT_TRUE(store->PutCheckpoint(b, {"agent b", 3, 0}).ok());
  ASSERT_TRUE(store->CreateSnapshot("of a", a, "oa", "agent a", 5).ok());

  // Appended but not yet committed when the delete starts: committed, then deleted.
  absl::Status late = absl::UnknownError("not called");
  store->Append(a, "ca", 2, Rows(5, 2), [&](absl::Status s) { late = s; });
  ASSERT_TRUE(store->DeleteSession(a).ok());
  EXPECT_TRUE(late.ok()) << late;

  EXPECT_EQ(store->GetSession(a).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ReadAll(*store, a).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->GetCheckpoint(a).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->DeleteSession(a).code(), absl::StatusCode::kNotFound);
  RawDb raw(options_.path);
  for (const char* table : {"transitions", "watermarks", "checkpoints"}) {
    EXPECT_EQ(raw.Int(absl::StrCat("SELECT count(*) FROM ", table, " WHERE session = ", a)), 0)
        << table;
  }

  // An append to the deleted session fails alone; a new session gets another id.
  EXPECT_EQ(AppendNow(*store, a, "ca", 3, Rows(7, 1)).code(), absl::StatusCode::kNotFound);
  absl::StatusOr<SessionRecord> c = store->CreateSession("c", "");
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->id, a);
  EXPECT_NE(c->id, b);

  absl::StatusOr<std::vector<Transition>> log_b = ReadAll(*store, b);
  ASSERT_TRUE(log_b.ok());
  ExpectSameRows(*log_b, Rows(100, 3));
  EXPECT_EQ(store->GetCheckpoint(b)->agent_state, "agent b");
  EXPECT_THAT(*store->Watermarks(b), ElementsAre(Pair("cb", 1)));
  absl::StatusOr<std::vector<Transition>> snapshot = ReadSnapshot(*store, "of a");
  ASSERT_TRUE(snapshot.ok()) << snapshot.status();
  ExpectSameRows(*snapshot, Rows(0, 5));
  EXPECT_EQ(store->GetSnapshot("of a")->session_name, "a");
}

// ---- Snapshots and restore ----

TEST_F(StoreTest, SnapshotLifecycle) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("src", "session opts")->id;
  store->Append(s, "c", 1, Rows(0, 5), nullptr);  // CreateSnapshot flushes it
  absl::StatusOr<SnapshotRecord> snap = store->CreateSnapshot("first", s, "snap opts", "agent", 3);
  ASSERT_TRUE(snap.ok()) << snap.status();
  EXPECT_EQ(snap->name, "first");
  EXPECT_EQ(snap->session_name, "src");
  EXPECT_EQ(snap->log_size, 3);
  ASSERT_TRUE(store->CreateSnapshot("all", s, "o", "", 5).ok());

  EXPECT_EQ(store->CreateSnapshot("first", s, "", "", 1).status().code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(store->CreateSnapshot("past", s, "", "", 6).status().code(),
            absl::StatusCode::kOutOfRange);
  EXPECT_EQ(store->CreateSnapshot("nobody", s + 99, "", "", 0).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store->CreateSnapshot("", s, "", "", 0).status().code(),
            absl::StatusCode::kInvalidArgument);

  absl::StatusOr<std::vector<SnapshotRecord>> list = store->ListSnapshots();
  ASSERT_TRUE(list.ok()) << list.status();
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].name, "all");
  EXPECT_EQ((*list)[1].name, "first");
  EXPECT_EQ((*list)[1].options, "snap opts");
  EXPECT_EQ((*list)[1].agent_state, "");  // left out of listings
  EXPECT_EQ((*list)[1].log_size, 3);

  absl::StatusOr<SnapshotRecord> got = store->GetSnapshot("first");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->agent_state, "agent");
  EXPECT_EQ(got->id, snap->id);
  absl::StatusOr<std::vector<Transition>> rows = ReadSnapshot(*store, "first");
  ASSERT_TRUE(rows.ok()) << rows.status();
  ExpectSameRows(*rows, Rows(0, 3));

  ASSERT_TRUE(store->DeleteSnapshot("first").ok());
  EXPECT_EQ(store->GetSnapshot("first").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ReadSnapshot(*store, "first").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->DeleteSnapshot("first").code(), absl::StatusCode::kNotFound);
  RawDb raw(options_.path);
  EXPECT_EQ(raw.Int(absl::StrCat("SELECT count(*) FROM snapshot_transitions WHERE snapshot = ",
                                 snap->id)),
            0);
  rows = ReadSnapshot(*store, "all");
  ASSERT_TRUE(rows.ok());
  ExpectSameRows(*rows, Rows(0, 5));
}

TEST_F(StoreTest, RestoreIntoANewSession) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("src", "old opts")->id;
  ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 4)).ok());
  ASSERT_TRUE(store->CreateSnapshot("snap", s, "snap opts", "agent bytes", 4).ok());

  absl::StatusOr<SessionRecord> copy = store->CreateSessionFromSnapshot("snap", "copy");
  ASSERT_TRUE(copy.ok()) << copy.status();
  EXPECT_NE(copy->id, s);
  EXPECT_EQ(copy->name, "copy");
  EXPECT_EQ(copy->options, "snap opts");
  EXPECT_EQ(copy->log_size, 4);
  EXPECT_EQ(store->GetSession(copy->id)->log_size, 4);
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, copy->id);
  ASSERT_TRUE(log.ok()) << log.status();
  ExpectSameRows(*log, Rows(0, 4));
  absl::StatusOr<CheckpointRecord> checkpoint = store->GetCheckpoint(copy->id);
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  EXPECT_EQ(checkpoint->agent_state, "agent bytes");
  EXPECT_EQ(checkpoint->log_size, 4);
  EXPECT_TRUE(store->Watermarks(copy->id)->empty());
  // Appends continue after the restored log.
  ASSERT_TRUE(AppendNow(*store, copy->id, "c", 2, Rows(50, 1)).ok());
  EXPECT_EQ(store->GetSession(copy->id)->log_size, 5);

  EXPECT_EQ(store->CreateSessionFromSnapshot("snap", "copy").status().code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(store->CreateSessionFromSnapshot("nope", "other").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store->GetSession(copy->id + 1).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(StoreTest, RestoreReplacesAnExistingSession) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("live", "old opts")->id;
  ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 5)).ok());
  ASSERT_TRUE(store->CreateSnapshot("at2", s, "snap opts", "agent at 2", 2).ok());
  ASSERT_TRUE(AppendNow(*store, s, "c", 2, Rows(5, 3)).ok());
  ASSERT_TRUE(store->PutCheckpoint(s, {"agent at 8", 8, 0}).ok());
  const int64_t created = store->GetSession(s)->created_unix_micros;

  absl::StatusOr<SessionRecord> replaced = store->ReplaceSessionFromSnapshot("at2", s);
  ASSERT_TRUE(replaced.ok()) << replaced.status();
  EXPECT_EQ(replaced->id, s);
  EXPECT_EQ(replaced->name, "live");
  EXPECT_EQ(replaced->options, "snap opts");
  EXPECT_EQ(replaced->log_size, 2);
  absl::StatusOr<SessionRecord> got = store->GetSession(s);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->options, "snap opts");
  EXPECT_EQ(got->log_size, 2);
  EXPECT_EQ(got->created_unix_micros, created);
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, s);
  ASSERT_TRUE(log.ok()) << log.status();
  ExpectSameRows(*log, Rows(0, 2));
  EXPECT_EQ(store->GetCheckpoint(s)->agent_state, "agent at 2");
  EXPECT_EQ(store->GetCheckpoint(s)->log_size, 2);
  EXPECT_TRUE(store->Watermarks(s)->empty());
  ASSERT_TRUE(AppendNow(*store, s, "c", 3, Rows(90, 1)).ok());
  log = ReadAll(*store, s);
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 3u);
  EXPECT_TRUE(SameTransition((*log)[2], Row(90)));
}

// A replace that fails leaves every part of the session as it was: for an unknown snapshot, and
// for a disk that fills up in the middle of the transaction.
TEST_F(StoreTest, FailedReplaceLeavesTheSessionUntouched) {
  FaultVfs& vfs = FaultVfs::Install();
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("live", "opts")->id;
  ASSERT_TRUE(AppendNow(*store, s, "c", 4, Rows(0, 300)).ok());
  ASSERT_TRUE(store->CreateSnapshot("small", s, "snap opts", "snap agent", 1).ok());
  ASSERT_TRUE(store->PutCheckpoint(s, {"agent", 300, 0}).ok());

  auto expect_untouched = [&](Store& st) {
    absl::StatusOr<SessionRecord> got = st.GetSession(s);
    ASSERT_TRUE(got.ok()) << got.status();
    EXPECT_EQ(got->options, "opts");
    EXPECT_EQ(got->log_size, 300);
    absl::StatusOr<std::vector<Transition>> log = ReadAll(st, s);
    ASSERT_TRUE(log.ok()) << log.status();
    ExpectSameRows(*log, Rows(0, 300));
    EXPECT_EQ(st.GetCheckpoint(s)->agent_state, "agent");
    EXPECT_THAT(*st.Watermarks(s), ElementsAre(Pair("c", 4)));
  };

  EXPECT_EQ(store->ReplaceSessionFromSnapshot("missing", s).status().code(),
            absl::StatusCode::kNotFound);
  expect_untouched(*store);
  EXPECT_EQ(store->ReplaceSessionFromSnapshot("small", s + 50).status().code(),
            absl::StatusCode::kNotFound);

  const int failed_before = vfs.writes_failed();
  {
    ScopedDiskFull full(vfs);
    absl::StatusOr<SessionRecord> replaced = store->ReplaceSessionFromSnapshot("small", s);
    EXPECT_EQ(replaced.status().code(), absl::StatusCode::kResourceExhausted) << replaced.status();
  }
  EXPECT_GT(vfs.writes_failed(), failed_before);
  expect_untouched(*store);
  store.reset();
  store = Open();
  ASSERT_NE(store, nullptr);
  expect_untouched(*store);
}

// ---- Failures ----

// A group commit that fails (a full disk) fails every append of the group with the reason and
// keeps none of its rows or watermarks. The sessions' later appends are refused, so that no row
// appended after a lost one lands, until the store is reopened (their sessions reloaded): then
// the same appends succeed when retried.
TEST_F(StoreTest, FailedGroupCommitFailsTheGroupAndRollsBack) {
  FaultVfs& vfs = FaultVfs::Install();
  options_.commit_delay = absl::Hours(1);  // one group: Flush commits it
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t a = store->CreateSession("a", "")->id;
  const int64_t b = store->CreateSession("b", "")->id;
  ASSERT_TRUE(AppendNow(*store, a, "ca", 1, Rows(0, 10)).ok());

  std::vector<absl::Status> statuses(3, absl::UnknownError("not called"));
  {
    ScopedDiskFull full(vfs);
    store->Append(a, "ca", 2, Rows(10, 500), [&](absl::Status s) { statuses[0] = s; });
    store->Append(b, "cb", 1, Rows(600, 5), [&](absl::Status s) { statuses[1] = s; });
    store->Append(a, "ca", 3, {}, [&](absl::Status s) { statuses[2] = s; });
    const absl::Status flushed = store->Flush();
    EXPECT_EQ(flushed.code(), absl::StatusCode::kResourceExhausted) << flushed;
    EXPECT_THAT(flushed.message(), HasSubstr(options_.path));
  }
  for (const absl::Status& s : statuses) {
    EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted) << s;
    EXPECT_EQ(s, statuses[0]);
  }
  EXPECT_EQ(store->GetSession(a)->log_size, 10);
  EXPECT_EQ(store->GetSession(b)->log_size, 0);
  EXPECT_THAT(*store->Watermarks(a), ElementsAre(Pair("ca", 1)));
  EXPECT_TRUE(store->Watermarks(b)->empty());
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, a);
  ASSERT_TRUE(log.ok()) << log.status();
  ExpectSameRows(*log, Rows(0, 10));

  // Retried with the disk back: refused, naming the failure, and nothing stored.
  for (const int64_t session : {a, b}) {
    const absl::Status refused = AppendNow(*store, session, "c", 9, Rows(700, 3));
    EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition) << refused;
    EXPECT_THAT(refused.message(), HasSubstr(statuses[0].message()));
  }
  EXPECT_EQ(store->GetSession(a)->log_size, 10);
  EXPECT_THAT(*store->Watermarks(a), ElementsAre(Pair("ca", 1)));

  // Retried after reopening: the rows land right after the committed ones.
  store.reset();
  store = Open();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(AppendNow(*store, a, "ca", 2, Rows(10, 500)).ok());
  ASSERT_TRUE(AppendNow(*store, b, "cb", 1, Rows(600, 5)).ok());
  log = ReadAll(*store, a);
  ASSERT_TRUE(log.ok());
  ExpectSameRows(*log, Rows(0, 510));
  EXPECT_THAT(*store->Watermarks(b), ElementsAre(Pair("cb", 1)));
}

// A session whose append failed takes appends again once a snapshot replaces its content.
TEST_F(StoreTest, AppendsRefusedAfterAFailureResumeWhenTheSessionIsReplaced) {
  FaultVfs& vfs = FaultVfs::Install();
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("a", "")->id;
  ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 10)).ok());
  ASSERT_TRUE(store->CreateSnapshot("ten", s, "opts", "agent", 10).ok());
  {
    ScopedDiskFull full(vfs);
    EXPECT_EQ(AppendNow(*store, s, "c", 2, Rows(10, 5)).code(),
              absl::StatusCode::kResourceExhausted);
  }
  EXPECT_EQ(AppendNow(*store, s, "c", 3, Rows(15, 5)).code(),
            absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(store->ReplaceSessionFromSnapshot("ten", s).ok());
  ASSERT_TRUE(AppendNow(*store, s, "c", 2, Rows(10, 5)).ok());
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, s);
  ASSERT_TRUE(log.ok()) << log.status();
  ExpectSameRows(*log, Rows(0, 15));
}

// An import's session is created of its staged log with its checkpoint in one transaction: a
// disk that fills up part way leaves no session at all (not a partial one that a restart would
// load), and the rows stay staged for another try.
TEST_F(StoreTest, ASessionCreatedWithItsLogExistsWhollyOrNotAtAll) {
  FaultVfs& vfs = FaultVfs::Install();
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const CheckpointRecord checkpoint{"agent", 300, 0};
  const int64_t staging = store->BeginStaging();
  ASSERT_TRUE(store->Stage(staging, 0, Rows(0, 200)).ok());
  ASSERT_TRUE(store->Stage(staging, 200, Rows(200, 100)).ok());
  const StagedSession staged{staging, 300, "imported", "opts", "", LogStart()};
  {
    ScopedDiskFull full(vfs);
    EXPECT_EQ(store->CreateSessionFromStaging(staged, checkpoint).status().code(),
              absl::StatusCode::kResourceExhausted);
  }
  EXPECT_TRUE(store->ListSessions()->empty());
  for (const int64_t size : {299, 301}) {
    StagedSession other = staged;
    other.size = size;
    EXPECT_EQ(store->CreateSessionFromStaging(other, {"", 0, 0}).status().code(),
              absl::StatusCode::kOutOfRange);
  }
  absl::StatusOr<SessionRecord> record = store->CreateSessionFromStaging(staged, checkpoint);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_EQ(record->log_size, 300);
  StagedSession empty = staged;
  empty.staging = store->BeginStaging();
  empty.size = 0;
  EXPECT_EQ(store->CreateSessionFromStaging(empty, {"", 0, 0}).status().code(),
            absl::StatusCode::kAlreadyExists);
  empty.name = "other";
  EXPECT_EQ(store->CreateSessionFromStaging(empty, {"", 4, 0}).status().code(),
            absl::StatusCode::kOutOfRange);
  store.reset();
  store = Open();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, record->id);
  ASSERT_TRUE(log.ok()) << log.status();
  ExpectSameRows(*log, Rows(0, 300));
  EXPECT_EQ(store->GetCheckpoint(record->id)->agent_state, "agent");
  EXPECT_EQ(store->GetCheckpoint(record->id)->log_size, 300);
  EXPECT_EQ(store->ListSessions()->size(), 1u);
}

TEST_F(StoreTest, AChangedValueInALogRowIsDataLossNotAnotherTransition) {
  int64_t s = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("c", "")->id;
    ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 6)).ok());
    ASSERT_TRUE(store->CreateSnapshot("snap", s, "o", "", 6).ok());
  }
  // Each a change that leaves the row well-formed: the state's values, the reward, the terminal
  // flag, the action, two rows' places swapped, a snapshot's next state.
  const std::vector<std::string> damages = {
      "UPDATE transitions SET state = zeroblob(length(state)) WHERE idx = 1",
      "UPDATE transitions SET reward = reward + 1 WHERE idx = 2",
      "UPDATE transitions SET terminal = 1 - terminal WHERE idx = 3",
      "UPDATE transitions SET action = action + 1 WHERE idx = 4",
      "UPDATE transitions SET idx = -1 WHERE idx = 0; UPDATE transitions SET idx = 0 WHERE idx = "
      "5; UPDATE transitions SET idx = 5 WHERE idx = -1",
      "UPDATE snapshot_transitions SET next_state = zeroblob(length(next_state)) WHERE idx = 1"};
  for (const std::string& damage : damages) {
    const std::string backup = Slurp(options_.path);
    { RawDb(options_.path).Exec(damage); }
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    const bool snapshot = damage.find("snapshot_transitions") != std::string::npos;
    const absl::Status status =
        snapshot ? store->ReadSnapshotLog(
                       "snap", [](int64_t, const Transition&) { return absl::OkStatus(); })
                 : ReadAll(*store, s).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss) << damage << ": " << status;
    EXPECT_THAT(status.message(), HasSubstr("checksum")) << damage;
    store.reset();
    std::ofstream(options_.path, std::ios::binary | std::ios::trunc) << backup;
  }
}

TEST_F(StoreTest, AVersion1FileGetsChecksumsForItsRows) {
  int64_t s = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("old", "")->id;
    ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 5)).ok());
    ASSERT_TRUE(store->CreateSnapshot("snap", s, "o", "", 5).ok());
  }
  {  // back to version 1: without what versions 2 to 5 added
    RawDb raw(options_.path);
    raw.Exec(
        "DROP INDEX sessions_by_request_id; DROP INDEX snapshots_by_request_id;"
        "ALTER TABLE sessions DROP COLUMN request_id; ALTER TABLE snapshots DROP COLUMN request_id;"
        "ALTER TABLE checkpoints DROP COLUMN steps; ALTER TABLE checkpoints DROP COLUMN episodes;"
        "ALTER TABLE checkpoints DROP COLUMN ingested; DROP TABLE snapshot_watermarks;"
        "ALTER TABLE transitions DROP COLUMN checksum;"
        "ALTER TABLE snapshot_transitions DROP COLUMN checksum;"
        "ALTER TABLE sessions DROP COLUMN checksum; ALTER TABLE checkpoints DROP COLUMN checksum;"
        "ALTER TABLE snapshots DROP COLUMN checksum; ALTER TABLE watermarks DROP COLUMN checksum;"
        "DROP TABLE generation; DROP TABLE log_starts; DROP TABLE snapshot_log_starts;"
        "ALTER TABLE snapshots DROP COLUMN steps; ALTER TABLE snapshots DROP COLUMN episodes;"
        "ALTER TABLE snapshots DROP COLUMN ingested; DROP TABLE import_staging; PRAGMA "
        "user_version = 1");
  }
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, s);
  ASSERT_TRUE(log.ok()) << log.status();
  ExpectSameRows(*log, Rows(0, 5));
  EXPECT_TRUE(
      store->ReadSnapshotLog("snap", [](int64_t, const Transition&) { return absl::OkStatus(); })
          .ok());
  EXPECT_EQ(RawDb(options_.path).Int("PRAGMA user_version"), kSchemaVersion);
}

TEST_F(StoreTest, CorruptLogIsDataLossNamingSessionAndIndex) {
  int64_t s = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("c", "")->id;
    ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 4)).ok());
  }
  {
    RawDb raw(options_.path);
    raw.Exec(absl::StrCat("UPDATE transitions SET next_state = x'00010203040506' WHERE session = ",
                          s, " AND idx = 2"));
  }
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  int seen = 0;
  absl::Status status = store->ReadLog(s, 0, [&](int64_t, const Transition&) {
    ++seen;
    return absl::OkStatus();
  });
  EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss) << status;
  EXPECT_THAT(status.message(), HasSubstr(absl::StrCat("session ", s)));
  EXPECT_THAT(status.message(), HasSubstr("index 2"));
  EXPECT_THAT(status.message(), HasSubstr("next_state"));
  EXPECT_EQ(seen, 2);

  {
    RawDb raw(options_.path);
    raw.Exec(absl::StrCat("DELETE FROM transitions WHERE session = ", s, " AND idx = 2"));
  }
  status = ReadAll(*store, s).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss) << status;
  EXPECT_THAT(status.message(), HasSubstr("index 2 is missing"));
}

TEST_F(StoreTest, OpenRefusesAFileThatIsNotSqlite) {
  const std::string junk(5000, 'j');
  { std::ofstream(options_.path, std::ios::binary) << junk; }
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options_);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(options_.path));
  EXPECT_THAT(store.status().message(), HasSubstr("not a dynamem database"));
  EXPECT_EQ(Slurp(options_.path), junk);
}

TEST_F(StoreTest, OpenRefusesAnotherApplicationsDatabase) {
  {
    RawDb raw(options_.path);
    raw.Exec("CREATE TABLE accounts (id INTEGER PRIMARY KEY); INSERT INTO accounts VALUES (7)");
  }
  const std::string before = Slurp(options_.path);
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options_);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(options_.path));
  EXPECT_THAT(store.status().message(), HasSubstr("not a dynamem database"));
  EXPECT_EQ(Slurp(options_.path), before);  // not even switched to WAL
}

TEST_F(StoreTest, OpenRefusesANewerSchema) {
  { ASSERT_NE(Open(), nullptr); }
  {
    RawDb raw(options_.path);
    EXPECT_EQ(raw.Int("PRAGMA user_version"), kSchemaVersion);
    raw.Exec(absl::StrCat("PRAGMA user_version = ", kSchemaVersion + 1));
  }
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options_);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(options_.path));
  EXPECT_THAT(store.status().message(), HasSubstr("newer"));
}

TEST_F(StoreTest, OpenReportsAMissingFolderWithThePath) {
  options_.path = dir_ + "/no/such/folder/dynamem.db";
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options_);
  EXPECT_FALSE(store.ok());
  EXPECT_THAT(store.status().message(), HasSubstr(options_.path));
}

// A writer held up (here by a `done` that waits, as a slow disk would) fills the queue to
// max_queued_rows; the next Append waits for room instead of growing it, and goes on once the
// writer does. A `done` may still append (on the writer's thread, it never waits).
TEST_F(StoreTest, AFullQueueMakesAppendsWait) {
  options_.max_group_rows = 10;
  options_.max_queued_rows = 30;
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("slow", "")->id;
  absl::Notification release;
  absl::Notification held;
  std::atomic<int> committed{0};
  store->Append(s, "c", 1, Rows(0, 10), [&](absl::Status status) {
    EXPECT_TRUE(status.ok()) << status;
    held.Notify();
    release.WaitForNotification();
    store->Append(s, "d", 1, {}, nullptr);  // from the writer's thread: taken at once
    ++committed;
  });
  held.WaitForNotification();
  for (int i = 1; i <= 3; ++i) {
    store->Append(s, "c", i + 1, Rows(10 * i, 10), [&](absl::Status) { ++committed; });
  }
  std::atomic<bool> returned{false};
  std::thread blocked([&] {
    store->Append(s, "c", 5, Rows(40, 10), [&](absl::Status) { ++committed; });
    returned = true;
  });
  absl::SleepFor(absl::Milliseconds(300));
  EXPECT_FALSE(returned.load()) << "an Append past max_queued_rows did not wait";
  release.Notify();
  blocked.join();
  EXPECT_TRUE(store->Flush().ok());
  EXPECT_EQ(committed.load(), 5);
  EXPECT_EQ(store->GetSession(s)->log_size, 50);
}

// Whatever the umask, the database, its WAL and its shared-memory file are the daemon's only.
TEST_F(StoreTest, OpenCreatesTheFileAndItsWalForTheOwnerOnly) {
  const mode_t umask_before = umask(0);
  std::unique_ptr<Store> store = Open();
  umask(umask_before);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateSession("robot", "").ok());
  for (const std::string suffix : {"", "-wal", "-shm"}) {
    struct stat st;
    ASSERT_EQ(stat((options_.path + suffix).c_str(), &st), 0) << suffix;
    EXPECT_EQ(st.st_mode & 0777, 0600) << options_.path << suffix;
  }
}

TEST_F(StoreTest, OpenRefusesAFileAnotherStoreHolds) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::unique_ptr<Store>> second = Store::Open(options_);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition) << second.status();
  EXPECT_THAT(second.status().message(), HasSubstr(options_.path));
  EXPECT_THAT(second.status().message(), HasSubstr("exclusive lock"));
  // The first store still writes, and once it is closed the file opens again.
  ASSERT_TRUE(store->CreateSession("robot", "").ok());
  store.reset();
  store = Open();
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->ListSessions()->size(), 1u);
}

TEST_F(StoreTest, OpenRefusesAFolderAnyoneMayWriteTo) {
  ASSERT_EQ(chmod(dir_.c_str(), 0777), 0);
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options_);
  ASSERT_EQ(chmod(dir_.c_str(), 0700), 0);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr("anyone may write"));
  EXPECT_FALSE(std::filesystem::exists(options_.path));
}

// ---- Crash ----

// A child process appends batches (pipelined, each acked through a pipe) and dies with _exit
// inside the done of its kCrashAfter-th ack: no destructor, no checkpoint of the WAL, appends
// still queued. Every batch acked must be in the file when the parent reopens it (WAL with
// synchronous=NORMAL is durable against a crash of the process).
TEST_F(StoreTest, AckedAppendsSurviveAProcessCrash) {
  constexpr int kBatches = 400, kRowsPerBatch = 25, kCrashAfter = 150;
  options_.durability = Durability::kNormal;
  options_.commit_delay = absl::ZeroDuration();
  options_.max_group_rows = 200;  // many groups before the crash
  int64_t s = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("crash", "")->id;
  }  // no connection is open across the fork

  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    close(fds[0]);
    absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options_);
    if (!store.ok()) _exit(2);
    std::atomic<int> acks{0};
    for (int b = 0; b < kBatches; ++b) {
      (*store)->Append(s, "robot", b, Rows(b * kRowsPerBatch, kRowsPerBatch),
                       [&, b](absl::Status status) {
                         if (!status.ok()) _exit(3);
                         const int32_t acked = b;
                         if (write(fds[1], &acked, sizeof(acked)) != sizeof(acked)) _exit(4);
                         if (acks.fetch_add(1) + 1 == kCrashAfter) _exit(0);
                       });
    }
    (*store)->Flush().IgnoreError();
    _exit(5);  // not reached: the crash comes first
  }
  close(fds[1]);
  std::vector<int32_t> acked;
  int32_t batch;
  while (read(fds[0], &batch, sizeof(batch)) == sizeof(batch)) acked.push_back(batch);
  close(fds[0]);
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  ASSERT_TRUE(WIFEXITED(wstatus));
  ASSERT_EQ(WEXITSTATUS(wstatus), 0);
  ASSERT_EQ(acked.size(), static_cast<size_t>(kCrashAfter));
  for (int i = 0; i < kCrashAfter; ++i) ASSERT_EQ(acked[i], i);  // acks in Append order

  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::vector<Transition>> log = ReadAll(*store, s);
  ASSERT_TRUE(log.ok()) << log.status();
  // Every acked batch, then possibly some committed but not acked: always whole batches.
  ASSERT_GE(log->size(), static_cast<size_t>(kCrashAfter * kRowsPerBatch));
  ASSERT_EQ(log->size() % kRowsPerBatch, 0u);
  ExpectSameRows(*log, Rows(0, static_cast<int>(log->size())));
  absl::StatusOr<std::vector<std::pair<std::string, int64_t>>> marks = store->Watermarks(s);
  ASSERT_TRUE(marks.ok());
  ASSERT_EQ(marks->size(), 1u);
  EXPECT_EQ((*marks)[0].second, static_cast<int64_t>(log->size() / kRowsPerBatch) - 1);
}

// ---- Integrity: record checksums, the marks, Check ----

// Each kind of row changed behind the store's back (its checksum left as it was) reads as
// DATA_LOSS naming it, is listed by Check with its table, and leaves the other session sound.
TEST_F(StoreTest, AChangedRecordOfAnyKindIsDataLossAndAFinding) {
  struct Damage {
    const char* table;
    const char* sql;  // %1 is the session id, %2 the snapshot's
  };
  const std::vector<Damage> damages = {
      {"sessions", "UPDATE sessions SET options = x'0102' WHERE id = %1"},
      {"checkpoints", "UPDATE checkpoints SET steps = steps + 1 WHERE session = %1"},
      {"watermarks", "UPDATE watermarks SET seq = seq + 1 WHERE session = %1"},
      {"snapshots", "UPDATE snapshots SET log_size = 2 WHERE id = %2"},
  };
  for (const Damage& damage : damages) {
    SCOPED_TRACE(damage.table);
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    int64_t s = 0, other = 0, snapshot = 0;
    {
      std::unique_ptr<Store> store = Open();
      ASSERT_NE(store, nullptr);
      s = store->CreateSession("damaged", "opts")->id;
      other = store->CreateSession("sound", "opts")->id;
      ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 3)).ok());
      ASSERT_TRUE(AppendNow(*store, other, "c", 1, Rows(10, 3)).ok());
      CheckpointRecord checkpoint;
      checkpoint.agent_state = "agent";
      checkpoint.log_size = 3;
      ASSERT_TRUE(store->PutCheckpoint(s, checkpoint).ok());
      snapshot = store->CreateSnapshot("snap", s, "opts", "agent", 3)->id;
    }
    {
      std::string sql = damage.sql;
      sql = absl::StrReplaceAll(sql, {{"%1", absl::StrCat(s)}, {"%2", absl::StrCat(snapshot)}});
      RawDb(options_.path).Exec(sql);
    }
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    absl::Status read;
    const std::string table = damage.table;
    if (table == "sessions") {
      absl::StatusOr<std::vector<SessionRecord>> list = store->ListSessions();
      ASSERT_TRUE(list.ok()) << list.status();
      ASSERT_EQ(list->size(), 2u);
      EXPECT_TRUE((*list)[1].damage.ok());  // "sound"
      read = (*list)[0].damage;
    } else if (table == "checkpoints") {
      read = store->GetCheckpoint(s).status();
    } else if (table == "watermarks") {
      read = store->Watermarks(s).status();
    } else {
      read = store->GetSnapshot("snap").status();
    }
    EXPECT_EQ(read.code(), absl::StatusCode::kDataLoss) << read;
    EXPECT_THAT(read.message(), HasSubstr("checksum"));
    EXPECT_TRUE(ReadAll(*store, other).ok());
    absl::StatusOr<std::vector<Finding>> findings = store->Check();
    ASSERT_TRUE(findings.ok()) << findings.status();
    ASSERT_EQ(findings->size(), 1u);
    EXPECT_EQ((*findings)[0].table, table);
    EXPECT_THAT(ToString((*findings)[0]), HasSubstr(table == "snapshots" ? "snap" : "damaged"));
  }
}

TEST_F(StoreTest, CheckNamesTheDamagedLogRowAndAMissingOne) {
  int64_t s = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("log", "")->id;
    ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 6)).ok());
    absl::StatusOr<std::vector<Finding>> findings = store->Check();
    ASSERT_TRUE(findings.ok()) << findings.status();
    EXPECT_TRUE(findings->empty());
  }
  {
    RawDb raw(options_.path);
    raw.Exec(absl::StrCat("UPDATE transitions SET action = 2 WHERE session = ", s, " AND idx = 1"));
    raw.Exec(absl::StrCat("DELETE FROM transitions WHERE session = ", s, " AND idx = 4"));
  }
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::vector<Finding>> findings = store->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  ASSERT_EQ(findings->size(), 2u);
  EXPECT_EQ((*findings)[0].table, "transitions");
  EXPECT_EQ((*findings)[0].row, 1);
  EXPECT_THAT((*findings)[0].what, HasSubstr("checksum"));
  EXPECT_EQ((*findings)[1].row, 4);
  EXPECT_THAT((*findings)[1].what, HasSubstr("missing"));
  EXPECT_THAT(ToString((*findings)[1]), HasSubstr("session 'log'"));
}

// A log whose last commits were lost (the database copied before them, as a damaged WAL frame
// drops every later one) is DATA_LOSS at the next open, not a shorter log; the loss is an open
// finding; restoring a snapshot into the session clears it.
TEST_F(StoreTest, ALogShorterThanAcknowledgedIsDataLoss) {
  int64_t s = 0;
  const std::string copy = dir_ + "/earlier.db";
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("short", "")->id;
    ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 4)).ok());
    ASSERT_TRUE(store->CreateSnapshot("snap", s, "", "", 4).ok());
  }
  std::filesystem::copy_file(options_.path, copy);
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(AppendNow(*store, s, "c", 2, Rows(4, 3)).ok());
  }
  std::filesystem::copy_file(copy, options_.path,
                             std::filesystem::copy_options::overwrite_existing);
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  ASSERT_EQ(store->open_findings().size(), 1u);
  EXPECT_THAT(store->open_findings()[0], HasSubstr("lost committed writes"));
  absl::Status status = ReadAll(*store, s).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss) << status;
  EXPECT_THAT(status.message(), HasSubstr("holds 4 transitions but 7 were acknowledged"));
  absl::StatusOr<std::vector<Finding>> findings = store->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  ASSERT_EQ(findings->size(), 1u);
  EXPECT_EQ((*findings)[0].table, "sessions");

  ASSERT_TRUE(store->ReplaceSessionFromSnapshot("snap", s).ok());
  EXPECT_TRUE(ReadAll(*store, s).ok());
  EXPECT_TRUE(store->Check()->empty());
}

TEST_F(StoreTest, AVersion2FileGetsChecksumsForItsRecords) {
  int64_t s = 0;
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("two", "opts", "req")->id;
    ASSERT_TRUE(AppendNow(*store, s, "c", 3, Rows(0, 2)).ok());
    CheckpointRecord checkpoint;
    checkpoint.agent_state = "agent";
    checkpoint.log_size = 2;
    checkpoint.steps = 9;
    ASSERT_TRUE(store->PutCheckpoint(s, checkpoint).ok());
    ASSERT_TRUE(store->CreateSnapshot("snap", s, "o", "a", 2, {{"c", 3}}).ok());
  }
  {  // back to version 2: without what versions 3 to 5 added
    RawDb raw(options_.path);
    raw.Exec(
        "ALTER TABLE sessions DROP COLUMN checksum; ALTER TABLE checkpoints DROP COLUMN checksum;"
        "ALTER TABLE snapshots DROP COLUMN checksum; ALTER TABLE watermarks DROP COLUMN checksum;"
        "ALTER TABLE snapshot_watermarks DROP COLUMN checksum; DROP TABLE generation;"
        "DROP TABLE log_starts; DROP TABLE snapshot_log_starts;"
        "ALTER TABLE snapshots DROP COLUMN steps; ALTER TABLE snapshots DROP COLUMN episodes;"
        "ALTER TABLE snapshots DROP COLUMN ingested; DROP TABLE import_staging; PRAGMA "
        "user_version = 2");
  }
  std::filesystem::remove(options_.path + ".marks");
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(store->open_findings().empty());
  EXPECT_EQ(RawDb(options_.path).Int("PRAGMA user_version"), kSchemaVersion);
  absl::StatusOr<SessionRecord> record = store->GetSession(s);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_EQ(record->request_id, "req");
  absl::StatusOr<CheckpointRecord> checkpoint = store->GetCheckpoint(s);
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  EXPECT_EQ(checkpoint->steps, 9);
  absl::StatusOr<ClientWatermarks> marks = store->Watermarks(s);
  ASSERT_TRUE(marks.ok()) << marks.status();
  EXPECT_EQ(*marks, (ClientWatermarks{{"c", 3}}));
  EXPECT_TRUE(store->GetSnapshot("snap").ok());
  absl::StatusOr<std::vector<Finding>> findings = store->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  EXPECT_TRUE(findings->empty());
  // A restore copies the snapshot's watermark rows with their checksums.
  ASSERT_TRUE(store->CreateSessionFromSnapshot("snap", "copy").ok());
  EXPECT_TRUE(store->Check()->empty());
}

// ---- Compaction ----

// A session "capped" of 100 rows, and the start a checkpoint at step 80 gives its log: row 60,
// 3 repeats, rewards in [-2.5, 0], rows 61 and 70 repeated. A checkpoint's trim deletes the rows
// before the new start in the checkpoint's transaction.
class LogStartTest : public StoreTest {
 protected:
  void SetUp() override {
    StoreTest::SetUp();
    vfs_ = &FaultVfs::Install();
    store_ = Open();
    ASSERT_NE(store_, nullptr);
    s_ = store_->CreateSession("capped", "opts")->id;
    ASSERT_TRUE(AppendNow(*store_, s_, "c", 1, Rows(0, 100)).ok());
    held_ = absl::StrCat("SELECT count(*) FROM transitions WHERE session = ", s_);
    lowest_ = absl::StrCat("SELECT min(idx) FROM transitions WHERE session = ", s_);
    trim_.index = 60;
    trim_.repeats = 3;
    trim_.reward_min = -2.5;
    trim_.reward_max = 0.0;
    trim_.repeated = {61, 70};
  }
  void TearDown() override {
    store_.reset();
    StoreTest::TearDown();
  }

  // The checkpoint trims the log to trim_; rows 100 to 109 follow.
  void Trim() {
    ASSERT_TRUE(store_->PutCheckpoint(s_, {"agent", 80, 0}, &trim_).ok());
    ASSERT_TRUE(AppendNow(*store_, s_, "c", 2, Rows(100, 10)).ok());
  }
  void Reopen() {
    store_.reset();
    store_ = Open();
    ASSERT_NE(store_, nullptr);
  }

  // After Trim: the start as trim_ gave it; reads (from it, and from 0) and Check follow it.
  void ExpectCompacted(Store& st) {
    absl::StatusOr<LogStart> start = st.GetLogStart(s_);
    ASSERT_TRUE(start.ok()) << start.status();
    EXPECT_EQ(start->index, 60);
    EXPECT_EQ(start->repeats, 3);
    EXPECT_EQ(start->reward_min, -2.5);
    EXPECT_EQ(start->reward_max, 0.0);
    EXPECT_THAT(start->repeated, ElementsAre(61, 70));
    EXPECT_EQ(st.GetSession(s_)->log_size, 110);
    absl::StatusOr<std::vector<Transition>> log = ReadAll(st, s_, 60);
    ASSERT_TRUE(log.ok()) << log.status();
    ExpectSameRows(*log, Rows(60, 50));
    int64_t first = -1;  // a read from 0 starts at the start
    ASSERT_TRUE(st.ReadLog(s_, 0, [&](int64_t index, const Transition&) {
                    if (first < 0) first = index;
                    return absl::OkStatus();
                  }).ok());
    EXPECT_EQ(first, 60);
    absl::StatusOr<std::vector<Finding>> findings = st.Check();
    ASSERT_TRUE(findings.ok()) << findings.status();
    EXPECT_TRUE(findings->empty()) << ToString(findings->front());
  }

  FaultVfs* vfs_ = nullptr;
  std::unique_ptr<Store> store_;
  int64_t s_ = 0;
  std::string held_, lowest_;  // SQL: the session's rows on disk, and its lowest index
  LogStart trim_;
};

TEST_F(LogStartTest, ATrimPastTheCheckpointOrOnAFullDiskChangesNothing) {
  LogStart beyond = trim_;
  beyond.index = 81;  // past what the checkpoint covers
  EXPECT_EQ(store_->PutCheckpoint(s_, {"agent", 80, 0}, &beyond).code(),
            absl::StatusCode::kOutOfRange);
  {
    ScopedDiskFull full(*vfs_);
    EXPECT_EQ(store_->PutCheckpoint(s_, {"agent", 80, 0}, &trim_).code(),
              absl::StatusCode::kResourceExhausted);
  }
  EXPECT_EQ(RawDb(options_.path).Int(held_), 100);
  EXPECT_EQ(store_->GetLogStart(s_)->index, 0);
}

TEST_F(LogStartTest, ACheckpointsTrimDeletesTheRowsBeforeItsStart) {
  ASSERT_TRUE(store_->PutCheckpoint(s_, {"agent", 80, 0}, &trim_).ok());
  EXPECT_EQ(RawDb(options_.path).Int(held_), 40);
  EXPECT_EQ(RawDb(options_.path).Int(lowest_), 60);
  LogStart earlier = trim_;
  earlier.index = 50;  // before the start: those rows are gone
  EXPECT_EQ(store_->PutCheckpoint(s_, {"agent", 80, 0}, &earlier).code(),
            absl::StatusCode::kOutOfRange);
}

TEST_F(LogStartTest, ReadsAndCheckFollowTheStartAcrossAReopen) {
  ASSERT_NO_FATAL_FAILURE(Trim());
  ExpectCompacted(*store_);
  ASSERT_NO_FATAL_FAILURE(Reopen());
  ExpectCompacted(*store_);
}

TEST_F(LogStartTest, ASnapshotKeepsTheStartAndARestoreGivesItBack) {
  ASSERT_NO_FATAL_FAILURE(Trim());
  ASSERT_TRUE(store_->CreateSnapshot("snap", s_, "o", "a", 105).ok());
  EXPECT_EQ(store_->GetSnapshotLogStart("snap")->index, 60);
  std::vector<int64_t> indices;
  ASSERT_TRUE(store_
                  ->ReadSnapshotLog("snap",
                                    [&](int64_t index, const Transition&) {
                                      indices.push_back(index);
                                      return absl::OkStatus();
                                    })
                  .ok());
  ASSERT_EQ(indices.size(), 45u);
  EXPECT_EQ(indices.front(), 60);
  absl::StatusOr<SessionRecord> copy = store_->CreateSessionFromSnapshot("snap", "copy");
  ASSERT_TRUE(copy.ok()) << copy.status();
  EXPECT_THAT(store_->GetLogStart(copy->id)->repeated, ElementsAre(61, 70));
  ASSERT_TRUE(ReadAll(*store_, copy->id, 60).ok());
  ASSERT_TRUE(store_->DeleteSnapshot("snap").ok());
  EXPECT_EQ(RawDb(options_.path).Int("SELECT count(*) FROM snapshot_log_starts"), 0);
}

// A changed start would hide rows or invent a gap.
TEST_F(LogStartTest, AChangedStartIsDataLossAFindingAndNotRepairedBlindly) {
  ASSERT_NO_FATAL_FAILURE(Trim());
  store_.reset();
  RawDb(options_.path).Exec(absl::StrCat("UPDATE log_starts SET start = 59 WHERE session = ", s_));
  ASSERT_NO_FATAL_FAILURE(Reopen());
  EXPECT_EQ(store_->GetLogStart(s_).status().code(), absl::StatusCode::kDataLoss);
  const absl::Status read = ReadAll(*store_, s_).status();
  EXPECT_EQ(read.code(), absl::StatusCode::kDataLoss) << read;
  EXPECT_THAT(read.message(), HasSubstr("log_starts"));
  absl::StatusOr<std::vector<Finding>> findings = store_->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  ASSERT_FALSE(findings->empty());
  EXPECT_EQ(findings->front().table, "log_starts");
  EXPECT_EQ(store_->RepairSession(s_).status().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(store_->DeleteSession(s_).ok());
  EXPECT_EQ(RawDb(options_.path)
                .Int(absl::StrCat("SELECT count(*) FROM log_starts WHERE session = ", s_)),
            0);
}

// The commit that held the last checkpoint lost (the database file as of the one before, the
// marks as of it): the older checkpoint is DATA_LOSS and a finding, not the session's silently,
// until a repair accepts it.
TEST_F(StoreTest, ALostCheckpointCommitIsDataLossUntilARepairAcceptsTheOneKept) {
  int64_t s = 0;
  const std::string saved = dir_ + "/saved.db";
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    s = store->CreateSession("a", "")->id;
    ASSERT_TRUE(AppendNow(*store, s, "c", 1, Rows(0, 10)).ok());
    ASSERT_TRUE(store->PutCheckpoint(s, {"older", 5, 0}).ok());
  }
  std::filesystem::copy_file(options_.path, saved);  // closed: the WAL is in the file
  {
    std::unique_ptr<Store> store = Open();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->PutCheckpoint(s, {"newer", 10, 0}).ok());
  }
  std::filesystem::copy_file(saved, options_.path,
                             std::filesystem::copy_options::overwrite_existing);
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  EXPECT_FALSE(store->open_findings().empty());  // the generation is behind the marks
  const absl::Status lost = store->GetCheckpoint(s).status();
  EXPECT_EQ(lost.code(), absl::StatusCode::kDataLoss) << lost;
  EXPECT_THAT(lost.message(), HasSubstr("not the one acknowledged last"));
  ASSERT_TRUE(ReadAll(*store, s).ok());  // the log itself is whole
  absl::StatusOr<std::vector<Finding>> findings = store->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  ASSERT_EQ(findings->size(), 1u);
  EXPECT_EQ(findings->front().table, "checkpoints");
  EXPECT_EQ(findings->front().session, s);

  absl::StatusOr<RepairReport> report = store->RepairSession(s);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->kept_transitions, 10);
  EXPECT_FALSE(report->dropped_checkpoint);
  EXPECT_EQ(store->GetCheckpoint(s)->agent_state, "older");
  store.reset();
  store = Open();
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(store->open_findings().empty());
  EXPECT_EQ(store->GetCheckpoint(s)->agent_state, "older");
}

// How a terminal transition ended goes into the same column as `terminal` (0 goes on, 1 ended
// unsaid, 2 goal, 3 failure): a row written without an ending reads and checks as before.
TEST_F(StoreTest, TheEndingOfATransitionIsStoredInItsTerminalColumn) {
  std::unique_ptr<Store> store = Open();
  ASSERT_NE(store, nullptr);
  const int64_t s = store->CreateSession("endings", "")->id;
  std::vector<Transition> rows = Rows(1, 4);
  rows[0].terminal = false;
  rows[1].terminal = true;
  rows[2].terminal = true;
  rows[2].ending = Ending::kGoal;
  rows[3].terminal = true;
  rows[3].ending = Ending::kFailure;
  ASSERT_TRUE(AppendNow(*store, s, "c", 1, rows).ok());
  absl::StatusOr<std::vector<Transition>> read = ReadAll(*store, s);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSameRows(*read, rows);
  RawDb raw(options_.path);
  for (int64_t idx = 0; idx < 4; ++idx) {
    EXPECT_EQ(raw.Int(absl::StrCat("SELECT terminal FROM transitions WHERE session = ", s,
                                   " AND idx = ", idx)),
              idx);
  }
  // A code outside 0..3 is damage.
  raw.Exec(absl::StrCat("UPDATE transitions SET terminal = 4 WHERE session = ", s, " AND idx = 3"));
  EXPECT_EQ(ReadAll(*store, s).status().code(), absl::StatusCode::kDataLoss);
}

}  // namespace
}  // namespace dynamem::server
