// Snapshots and restores over a real Store in a temporary folder, in process: restores over
// existing sessions racing with creates for a memory budget that holds one more session, the
// daemon's estimate after each kind of change, the counters a restored session reports, and a
// snapshot of a schema-4 file.
#include <sqlite3.h>

#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "proto/convert/transitions.h"
#include "server/session/session.h"
#include "server/session/session_manager.h"
#include "server/store/store.h"
#include "tests/testing/manager_test.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/test_dir.h"

namespace dynamem::server {
namespace {

using dynamem::testing::PendulumSession;
using dynamem::testing::PendulumTransitions;
using ::testing::HasSubstr;
using ::testing::UnorderedElementsAre;

NewSession Pendulum(const std::string& name, v1::Algorithm algorithm) {
  return {name, PendulumSession(algorithm).SerializeAsString(), ""};
}

SnapshotRestore Replace(const std::string& snapshot, const std::string& session) {
  SnapshotRestore restore;
  restore.snapshot = snapshot;
  restore.target = SnapshotRestore::Target::kReplace;
  restore.replace = SessionRef::Named(session);
  return restore;
}

class SnapshotRestoreTest : public dynamem::testing::ManagerTest {
 protected:
  SnapshotRestoreTest() : ManagerTest("snapshot_restore_test") {}
  std::vector<std::string> Names() const {
    std::vector<std::string> names;
    for (const auto& session : manager_->List()) names.push_back(session->name());
    return names;
  }
  // Ingests `n` transitions as batch `sequence` of the client "logger" and waits for the commit.
  void Ingest(Session& session, uint64_t sequence, int n) {
    absl::Notification durable;
    absl::Status committed;
    std::vector<v1::Transition> batch = PendulumTransitions(n, sequence + 2);
    google::protobuf::RepeatedPtrField<v1::Transition> transitions(batch.begin(), batch.end());
    const absl::Status accepted =
        session.Ingest("i:logger", sequence, FromProto(transitions), [&](absl::Status s, uint64_t) {
          committed = s;
          durable.Notify();
        });
    ASSERT_TRUE(accepted.ok()) << accepted;
    durable.WaitForNotification();
    ASSERT_TRUE(committed.ok()) << committed;
  }
};

// Two restores of an agent's snapshot over model-only sessions and two creates of such agents,
// all at once, for a budget with room for one agent more (and its weights once more, for its
// checkpoint): one call wins, the others are refused
// for the budget naming its flag, the sessions stay within it, and nothing of the losers is left
// (the replaced sessions as they were, no session made, the same after a restart).
TEST_F(SnapshotRestoreTest, ReplacingRestoresAndCreatesCannotEachPassTheBudgetAlone) {
  const uint64_t agent =
      *Session::PlannedBytes(Pendulum("x", v1::ALGORITHM_SARSA).options, /*samples=*/0);
  const uint64_t weights = *Session::PlannedWeightBytes(Pendulum("x", v1::ALGORITHM_SARSA).options);
  manager_options_.memory_budget_bytes = agent + weights + agent / 2;
  Open();
  ASSERT_TRUE(manager_->Create(Pendulum("source", v1::ALGORITHM_SARSA)).ok());
  ASSERT_TRUE(manager_->CreateSnapshot({SessionRef::Named("source"), "agent", ""}).ok());
  ASSERT_TRUE(manager_->Delete(SessionRef::Named("source")).ok());
  for (const char* name : {"a", "b"}) {
    ASSERT_TRUE(manager_->Create(Pendulum(name, v1::ALGORITHM_NONE)).ok());
  }
  const std::string model_only = (*manager_->Find(SessionRef::Named("a")))->options();
  const uint64_t before = manager_->EstimatedBytes();
  ASSERT_LT(before + agent + weights, manager_options_.memory_budget_bytes);

  std::vector<absl::Status> answers(4);
  std::vector<std::thread> calls;
  calls.emplace_back(
      [&] { answers[0] = manager_->RestoreSnapshot(Replace("agent", "a")).status(); });
  calls.emplace_back(
      [&] { answers[1] = manager_->RestoreSnapshot(Replace("agent", "b")).status(); });
  calls.emplace_back(
      [&] { answers[2] = manager_->Create(Pendulum("c", v1::ALGORITHM_SARSA)).status(); });
  calls.emplace_back(
      [&] { answers[3] = manager_->Create(Pendulum("d", v1::ALGORITHM_SARSA)).status(); });
  for (std::thread& t : calls) t.join();

  int won = 0;
  for (const absl::Status& answer : answers) {
    if (answer.ok()) {
      ++won;
      continue;
    }
    EXPECT_TRUE(absl::IsResourceExhausted(answer)) << answer;
    EXPECT_EQ(ReasonOf(answer), reason::kMemoryBudgetExceeded) << answer;
    EXPECT_THAT(answer.message(), HasSubstr("--memory_budget_bytes"));
  }
  EXPECT_EQ(won, 1);
  EXPECT_LE(manager_->EstimatedBytes(), manager_options_.memory_budget_bytes);
  std::vector<std::string> expected = {"a", "b"};
  if (answers[2].ok()) expected.push_back("c");
  if (answers[3].ok()) expected.push_back("d");
  for (int replaced = 0; replaced < 2; ++replaced) {
    if (answers[replaced].ok()) continue;
    absl::StatusOr<std::shared_ptr<Session>> kept =
        manager_->Find(SessionRef::Named(replaced == 0 ? "a" : "b"));
    ASSERT_TRUE(kept.ok()) << kept.status();
    EXPECT_EQ((*kept)->options(), model_only);
  }
  EXPECT_THAT(Names(), ::testing::UnorderedElementsAreArray(expected));
  Close();
  Open();
  EXPECT_THAT(Names(), ::testing::UnorderedElementsAreArray(expected));
  EXPECT_LE(manager_->EstimatedBytes(), manager_options_.memory_budget_bytes);
}

// The daemon's estimate, kept as the sessions learn rather than summed when asked, is the sum
// of its sessions' estimates after each kind of change: creates, learning, a restore into a
// new session and over one, a delete, a restart.
TEST_F(SnapshotRestoreTest, TheEstimateIsTheSumOfTheSessionsAfterEveryChange) {
  Open();
  const auto sum = [&] {
    uint64_t bytes = 0;
    for (const auto& session : manager_->List()) bytes += session->estimated_bytes();
    return bytes;
  };
  EXPECT_EQ(manager_->EstimatedBytes(), 0u);
  ASSERT_TRUE(manager_->Create(Pendulum("agent", v1::ALGORITHM_SARSA)).ok());
  ASSERT_TRUE(manager_->Create(Pendulum("model", v1::ALGORITHM_NONE)).ok());
  EXPECT_EQ(manager_->EstimatedBytes(), sum());
  const uint64_t created = manager_->EstimatedBytes();
  Ingest(**manager_->Find(SessionRef::Named("model")), 1, 300);
  Ingest(**manager_->Find(SessionRef::Named("agent")), 1, 100);
  EXPECT_GT(manager_->EstimatedBytes(), created);
  EXPECT_EQ(manager_->EstimatedBytes(), sum());

  ASSERT_TRUE(manager_->CreateSnapshot({SessionRef::Named("model"), "model-300", ""}).ok());
  SnapshotRestore copy;
  copy.snapshot = "model-300";
  copy.target = SnapshotRestore::Target::kNewSession;
  copy.new_session = "copy";
  ASSERT_TRUE(manager_->RestoreSnapshot(copy).ok());
  EXPECT_EQ(manager_->EstimatedBytes(), sum());
  ASSERT_TRUE(manager_->RestoreSnapshot(Replace("model-300", "agent")).ok());
  EXPECT_EQ(manager_->EstimatedBytes(), sum());
  ASSERT_TRUE(manager_->Delete(SessionRef::Named("model")).ok());
  EXPECT_EQ(manager_->EstimatedBytes(), sum());
  const uint64_t kept = manager_->EstimatedBytes();

  Close();
  Open();
  EXPECT_EQ(manager_->EstimatedBytes(), sum());
  EXPECT_EQ(manager_->EstimatedBytes(), kept);
}

// A session restored from a snapshot, into a new session or over the one it was taken of,
// reports the steps, episodes and transitions ingested it had at the snapshot, and keeps them
// across a restart.
TEST_F(SnapshotRestoreTest, ARestoredSessionReportsTheCountersOfItsSnapshot) {
  Open();
  absl::StatusOr<std::shared_ptr<Session>> session =
      manager_->Create(Pendulum("s", v1::ALGORITHM_SARSA));
  ASSERT_TRUE(session.ok()) << session.status();
  Ingest(**session, 1, 30);
  ASSERT_TRUE(manager_->CreateSnapshot({SessionRef::Named("s"), "thirty", ""}).ok());
  Ingest(**session, 2, 20);
  EXPECT_EQ((*session)->Stats().ingested, 50u);

  SnapshotRestore copy;
  copy.snapshot = "thirty";
  copy.target = SnapshotRestore::Target::kNewSession;
  copy.new_session = "copy";
  absl::StatusOr<std::shared_ptr<Session>> restored = manager_->RestoreSnapshot(copy);
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ((*restored)->Stats().ingested, 30u);
  restored = manager_->RestoreSnapshot(Replace("thirty", "s"));
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ((*restored)->Stats().ingested, 30u);
  EXPECT_EQ((*restored)->Stats().logged_transitions, 30u);
  session->reset();
  restored->reset();
  Close();
  Open();
  for (const char* name : {"s", "copy"}) {
    absl::StatusOr<std::shared_ptr<Session>> loaded = manager_->Find(SessionRef::Named(name));
    ASSERT_TRUE(loaded.ok()) << loaded.status();
    EXPECT_EQ((*loaded)->Stats().ingested, 30u) << name;
  }
}

// A snapshot written by schema 4 (no counters) reads
// and restores after the migration, with zero counters; the file checks sound; a snapshot
// taken then keeps its counters and agent bytes exactly.
TEST_F(SnapshotRestoreTest, ASnapshotOfASchema4FileStillLoads) {
  const std::string path = dir_ + "/dynamem.db";
  const std::string agent(3 << 20, 'a');  // more than one chunk of blob I/O
  int64_t id = 0;
  {
    StoreOptions options;
    options.path = path;
    std::unique_ptr<Store> store = *Store::Open(options);
    id = store->CreateSession("s", "opts")->id;
    ASSERT_TRUE(store->CreateSnapshot("old", id, "o", agent, 0).ok());
  }
  {  // back to schema 4: without the counters (the agent state's place is the migration's)
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    const char* sql =
        "ALTER TABLE snapshots DROP COLUMN steps; ALTER TABLE snapshots DROP COLUMN episodes;"
        "ALTER TABLE snapshots DROP COLUMN ingested; DROP TABLE import_staging;"
        "PRAGMA user_version = 4;";
    ASSERT_EQ(sqlite3_exec(db, sql, nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
    sqlite3_close(db);
  }
  StoreOptions options;
  options.path = path;
  std::unique_ptr<Store> store = *Store::Open(options);
  absl::StatusOr<SnapshotRecord> old = store->GetSnapshot("old");
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ(old->agent_state, agent);
  EXPECT_EQ(old->counters.steps, 0);
  EXPECT_EQ(old->counters.ingested, 0);
  ASSERT_TRUE(store->CreateSessionFromSnapshot("old", "copy").ok());
  ASSERT_TRUE(store->CreateSnapshot("new", id, "o", agent, 0, {}, "", {7, 2, 5}).ok());
  absl::StatusOr<SnapshotRecord> fresh = store->GetSnapshot("new");
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_EQ(fresh->agent_state, agent);
  EXPECT_EQ(fresh->counters.steps, 7);
  EXPECT_EQ(fresh->counters.episodes, 2);
  EXPECT_EQ(fresh->counters.ingested, 5);
  absl::StatusOr<std::vector<Finding>> findings = store->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  EXPECT_TRUE(findings->empty());
}

}  // namespace
}  // namespace dynamem::server
