// SessionManager and Session over a real Store in a temporary folder, in process: what the
// service tests cannot time or provoke, such as a Control step answered but not yet learned when
// its session is replaced (the service's LearningQueue makes it a moment later), or a full disk at
// a checkpoint.
#include "server/session/session_manager.h"

#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/admin.h"
#include "proto/convert/predictions.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/status_details.h"
#include "proto/convert/stored_options.h"
#include "proto/convert/transitions.h"
#include "server/service/session_stream.h"
#include "server/session/session.h"
#include "server/store/store.h"
#include "tests/server/store/store_fault_vfs.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/test_dir.h"

namespace dynamem::server {
namespace {

using dynamem::testing::PendulumSession;
using dynamem::testing::PendulumStartRequest;
using dynamem::testing::PendulumStepRequest;
using dynamem::testing::PendulumTransitions;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Pair;

SessionRef Ref(const std::string& name) { return SessionRef::Named(name); }

class SessionManagerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = dynamem::testing::TestDir("session_manager_test");
    vfs_ = &testing::FaultVfs::Install();  // disarmed: a plain disk until a test arms it
    Open();
  }
  void TearDown() override {
    Close();
    std::filesystem::remove_all(dir_);
  }
  void Open() {
    StoreOptions options;
    options.path = dir_ + "/dynamem.db";
    absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
    absl::StatusOr<std::unique_ptr<SessionManager>> manager =
        SessionManager::Open(store_.get(), manager_options_);
    ASSERT_TRUE(manager.ok()) << manager.status();
    manager_ = *std::move(manager);
  }
  void Close() {
    manager_.reset();
    store_.reset();
  }

  std::shared_ptr<Session> Create(const std::string& name) {
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
    absl::StatusOr<std::shared_ptr<Session>> session = manager_->Create(FromProto(request));
    EXPECT_TRUE(session.ok()) << session.status();
    return session.ok() ? *session : nullptr;
  }
  // Batch `sequence` of `n` transitions from the client "logger": the refusal, or the status of
  // its commit, with the number of transitions it stored.
  absl::Status IngestBatch(Session& session, uint64_t sequence, int n, uint64_t* stored = nullptr) {
    v1::IngestRequest request;
    ToProto(Ref(session.name()), request.mutable_session());
    request.set_client_id("logger");
    request.set_sequence(sequence);
    for (const v1::Transition& t : PendulumTransitions(n, sequence + 2)) {
      *request.add_transitions() = t;
    }
    absl::Notification durable;
    absl::Status committed;
    uint64_t count = 0;
    const absl::Status accepted = session.Ingest(
        "i:logger", sequence, FromProto(request.transitions()), [&](absl::Status s, uint64_t c) {
          committed = s;
          count = c;
          durable.Notify();
        });
    if (!accepted.ok()) return accepted;
    durable.WaitForNotification();
    if (stored != nullptr) *stored = count;
    return committed;
  }
  // `session`'s answers to `predict` are those of the session a restart (Close, Open) replays
  // from the store: the live model is the log's.
  void ExpectTheSameAnswersAfterARestart(std::shared_ptr<Session> session,
                                         const v1::PredictRequest& predict) {
    const auto answers = [&](Session& s) {
      absl::StatusOr<std::vector<ForwardAnswer>> predictions =
          s.Predict(FromProto(predict.queries()));
      EXPECT_TRUE(predictions.ok());
      v1::PredictResponse response;
      for (const ForwardAnswer& p : predictions.value_or(std::vector<ForwardAnswer>())) {
        dynamem::ToProto(p, s.state_names(), response.add_predictions());
      }
      return response.SerializeAsString();
    };
    const std::string live = answers(*session);
    ASSERT_TRUE(store_->Flush().ok());
    const std::string name = session->name();
    session.reset();
    Close();
    Open();
    absl::StatusOr<std::shared_ptr<Session>> reloaded = manager_->Find(Ref(name));
    ASSERT_TRUE(reloaded.ok()) << reloaded.status();
    EXPECT_EQ(answers(**reloaded), live);
  }
  // One durable batch of `n` transitions.
  void Ingest(Session& session, int n) { ASSERT_TRUE(IngestBatch(session, 1, n).ok()); }
  // Starts an episode and answers one step of it: that step's learning is left pending.
  void AnswerOneStep(Session& session) {
    const PendulumDynamics dynamics = *PendulumDynamics::Create({});
    double state[2] = {M_PI, 0.0};
    ControlAnswer response;
    ASSERT_TRUE(session
                    .Control("c:robot",
                             FromProto(PendulumStartRequest(session.name(), "robot", 1, state)),
                             &response)
                    .ok());
    session.LearnPending();
    ASSERT_TRUE(session
                    .Control("c:robot",
                             FromProto(PendulumStepRequest(dynamics, 2, response.action, state)),
                             &response)
                    .ok());
  }
  uint64_t MemorySize(const std::string& name) {
    absl::StatusOr<std::shared_ptr<Session>> session = manager_->Find(Ref(name));
    EXPECT_TRUE(session.ok()) << session.status();
    if (!session.ok()) return 0;
    return (*session)->Stats().memory_samples;
  }

  std::string dir_;
  SessionManagerOptions manager_options_;  // what Open gives the manager
  testing::FaultVfs* vfs_ = nullptr;
  std::unique_ptr<Store> store_;
  std::unique_ptr<SessionManager> manager_;
};

// The old session's answered step is learned before the store replaces the log, so it is in
// neither the restored session nor the restored log: the session is the snapshot's, before a
// restart and after.
TEST_F(SessionManagerTest, AStepPendingWhenItsSessionIsReplacedIsNotStoredInTheReplacement) {
  std::shared_ptr<Session> old = Create("arm");
  ASSERT_NE(old, nullptr);
  Ingest(*old, 200);
  ASSERT_TRUE(manager_->CreateSnapshot({Ref("arm"), "before", ""}).ok());

  AnswerOneStep(*old);
  SnapshotRestore restore;
  restore.snapshot = "before";
  restore.target = SnapshotRestore::Target::kReplace;
  restore.replace = Ref("arm");
  ASSERT_TRUE(manager_->RestoreSnapshot(restore).ok());
  old->LearnPending();  // as the service's LearningQueue would, after the answer was written
  old->Stats();         // a closed session still answers Stats; its calls answer NOT_FOUND
  ControlAnswer response;
  double state[2] = {0.0, 0.0};
  EXPECT_EQ(
      old->Control("c:robot", FromProto(PendulumStartRequest("arm", "robot", 3, state)), &response)
          .code(),
      absl::StatusCode::kNotFound);

  EXPECT_EQ(MemorySize("arm"), 200u);
  Close();
  Open();
  EXPECT_EQ(MemorySize("arm"), 200u);
}

// A checkpoint that could not be stored stays due: the next round stores it even though the
// agent learned nothing since.
TEST_F(SessionManagerTest, ACheckpointThatFailedIsRetriedAtTheNextRound) {
  std::shared_ptr<Session> session = Create("arm");
  ASSERT_NE(session, nullptr);
  Ingest(*session, 20);
  AnswerOneStep(*session);
  session->LearnPending();
  ASSERT_TRUE(store_->Flush().ok());
  {
    testing::ScopedDiskFull full(*vfs_);
    EXPECT_FALSE(manager_->CheckpointAll().ok());
  }
  EXPECT_TRUE(session->dirty());
  ASSERT_TRUE(manager_->CheckpointAll().ok());
  absl::StatusOr<CheckpointRecord> checkpoint = store_->GetCheckpoint(session->id());
  ASSERT_TRUE(checkpoint.ok()) << checkpoint.status();
  EXPECT_EQ(checkpoint->log_size, 21);  // the 20 ingested transitions and the answered step
}

// A batch whose commit fails (a full disk) was learned but is not in the log. Nothing after it
// may land in the log or raise the client's watermark past it, or the client, told that a later
// batch is durable, would drop it: the session refuses to learn, store and checkpoint until it
// is reloaded from the store (the next checkpoint round), and the resent batch is then stored.
TEST_F(SessionManagerTest, AFailedAppendStopsTheSessionUntilItIsReloaded) {
  std::shared_ptr<Session> session = Create("arm");
  ASSERT_NE(session, nullptr);
  ASSERT_TRUE(IngestBatch(*session, 1, 20).ok());
  {
    testing::ScopedDiskFull full(*vfs_);
    const absl::Status lost = IngestBatch(*session, 2, 10);
    EXPECT_EQ(lost.code(), absl::StatusCode::kResourceExhausted) << lost;
  }
  for (const uint64_t sequence : {2, 3}) {
    const absl::Status refused = IngestBatch(*session, sequence, 10);
    EXPECT_EQ(refused.code(), absl::StatusCode::kUnavailable) << refused;
    EXPECT_THAT(refused.message(), HasSubstr("could not store its transitions"));
    EXPECT_THAT(refused.message(), HasSubstr("rolled back"));  // the commit's own message
  }
  double state[2] = {M_PI, 0.0};
  ControlAnswer response;
  EXPECT_EQ(
      session
          ->Control("c:robot", FromProto(PendulumStartRequest("arm", "robot", 1, state)), &response)
          .code(),
      absl::StatusCode::kUnavailable);
  EXPECT_FALSE(manager_->CheckpointAll().ok());
  // The failed group's callbacks run before the writer marks it done, so a Flush right after
  // them may still wait for it and report its failure; the next one waits for nothing failed.
  store_->Flush().IgnoreError();
  const absl::Status flushed = store_->Flush();
  ASSERT_TRUE(flushed.ok()) << flushed;
  EXPECT_EQ(store_->GetSession(session->id())->log_size, 20);
  EXPECT_THAT(*store_->Watermarks(session->id()), ElementsAre(Pair("i:logger", 1)));

  // Not while the disk is still full (it would fail again at once).
  {
    testing::ScopedDiskFull full(*vfs_);
    const absl::Status waits = manager_->ReloadStopped();
    EXPECT_EQ(waits.code(), absl::StatusCode::kResourceExhausted) << waits;
    EXPECT_EQ(manager_->Find(Ref("arm"))->get(), session.get());
  }
  // Then the checkpoint round reloads it from the store: a stream still on the old one ends
  // ABORTED (the client library reconnects), and the resent batch is stored.
  ASSERT_TRUE(manager_->ReloadStopped().ok());
  const absl::Status old = IngestBatch(*session, 2, 10);
  EXPECT_EQ(old.code(), absl::StatusCode::kAborted) << old;
  EXPECT_THAT(old.message(), HasSubstr("reloaded from the store"));
  EXPECT_EQ(MemorySize("arm"), 20u);
  absl::StatusOr<std::shared_ptr<Session>> reloaded = manager_->Find(Ref("arm"));
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  EXPECT_NE(reloaded->get(), session.get());
  EXPECT_EQ((*reloaded)->ClientNumbering("i:logger").durable, 1u);
  uint64_t stored = 0;
  ASSERT_TRUE(IngestBatch(**reloaded, 2, 10, &stored).ok());
  EXPECT_EQ(stored, 10u);
  EXPECT_EQ(MemorySize("arm"), 30u);
  EXPECT_TRUE(manager_->CheckpointAll().ok());
  EXPECT_TRUE(manager_->ReloadStopped().ok());  // nothing stopped: nothing reloaded
  EXPECT_EQ(manager_->Find(Ref("arm"))->get(), reloaded->get());

  // A restart finds what the reloaded session stored.
  session.reset();
  reloaded->reset();
  Close();
  Open();
  EXPECT_EQ(MemorySize("arm"), 30u);
  EXPECT_EQ(store_->GetSession(manager_->Find(Ref("arm")).value()->id())->log_size, 30);
}

// Nobody needs to call ReloadStopped: the checkpoint thread polls for stopped sessions.
TEST_F(SessionManagerTest, TheCheckpointThreadReloadsAStoppedSession) {
  std::shared_ptr<Session> session = Create("arm");
  ASSERT_NE(session, nullptr);
  ASSERT_TRUE(IngestBatch(*session, 1, 20).ok());
  {
    testing::ScopedDiskFull full(*vfs_);
    EXPECT_EQ(IngestBatch(*session, 2, 10).code(), absl::StatusCode::kResourceExhausted);
  }
  const auto deadline = absl::Now() + absl::Seconds(60);
  while (manager_->Find(Ref("arm")).value() == session && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(20));
  }
  absl::StatusOr<std::shared_ptr<Session>> reloaded = manager_->Find(Ref("arm"));
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  ASSERT_NE(*reloaded, session) << "not reloaded within 60 s";
  uint64_t stored = 0;
  ASSERT_TRUE(IngestBatch(**reloaded, 2, 10, &stored).ok());
  EXPECT_EQ(stored, 10u);
}

// A delete that the store cannot carry out (a full disk) leaves the session listed, closed, so
// that it can be retried; it is gone once the retry succeeds, also after a restart.
TEST_F(SessionManagerTest, AFailedDeleteCanBeRetried) {
  std::shared_ptr<Session> session = Create("arm");
  ASSERT_NE(session, nullptr);
  Ingest(*session, 20);
  {
    testing::ScopedDiskFull full(*vfs_);
    EXPECT_EQ(manager_->Delete(Ref("arm")).code(), absl::StatusCode::kResourceExhausted);
  }
  ASSERT_TRUE(manager_->Find(Ref("arm")).ok());
  const absl::Status closed = IngestBatch(*session, 2, 5);
  EXPECT_EQ(closed.code(), absl::StatusCode::kNotFound) << closed;
  EXPECT_THAT(closed.message(), HasSubstr("retry"));
  v1::CreateSessionRequest again;
  again.set_name("arm");
  *again.mutable_options() = PendulumSession(v1::ALGORITHM_SARSA);
  EXPECT_EQ(manager_->Create(FromProto(again)).status().code(), absl::StatusCode::kAlreadyExists);
  ASSERT_TRUE(manager_->Delete(Ref("arm")).ok());
  EXPECT_EQ(manager_->Find(Ref("arm")).status().code(), absl::StatusCode::kNotFound);
  session.reset();
  Close();
  Open();
  EXPECT_EQ(manager_->Find(Ref("arm")).status().code(), absl::StatusCode::kNotFound);
}

// A step resent because its answer was lost (Reconnect) is answered as it was: the client
// applies that action and echoes it, so the session learns the transition the robot made. A
// client that applied another action than answered (an override) is learned as it stands. Either
// way the live model is the one a restart replays from the log.
TEST_F(SessionManagerTest, AResentStepIsAnsweredAsItWasAndEchoesAreLearnedAsMade) {
  v1::CreateSessionRequest create;
  create.set_name("arm");
  *create.mutable_options() = PendulumSession(v1::ALGORITHM_DYNA);
  create.mutable_options()->mutable_agent()->mutable_exploration()->set_initial(1.0);
  absl::StatusOr<std::shared_ptr<Session>> created = manager_->Create(FromProto(create));
  ASSERT_TRUE(created.ok()) << created.status();
  std::shared_ptr<Session> session = *created;
  Ingest(*session, 300);

  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  double state[2] = {2.0, 1.0};
  ControlAnswer first;
  ASSERT_TRUE(
      session->Control("c:robot", FromProto(PendulumStartRequest("arm", "robot", 1, state)), &first)
          .ok());
  for (int i = 0; i < 20; ++i) {  // every action random: a fresh choice would differ soon
    ControlAnswer again;
    ASSERT_TRUE(
        session
            ->Control("c:robot", FromProto(PendulumStartRequest("arm", "robot", 1, state)), &again)
            .ok());
    ASSERT_EQ(again.action, first.action) << "resend " << i;
  }
  ControlAnswer second;
  ASSERT_TRUE(session
                  ->Control("c:robot",
                            FromProto(PendulumStepRequest(dynamics, 2, first.action, state)),
                            &second)
                  .ok());
  const double s2[2] = {state[0], state[1]};
  const int overridden = (second.action + 1) % 3;
  ControlAnswer third;
  ASSERT_TRUE(session
                  ->Control("c:robot",
                            FromProto(PendulumStepRequest(dynamics, 3, overridden, state)), &third)
                  .ok());

  v1::PredictRequest predict;
  for (int action = 0; action < 3; ++action) {
    v1::PredictQuery* q = predict.add_queries();
    q->add_state(s2[0]);
    q->add_state(s2[1]);
    q->set_action(action);
  }
  ExpectTheSameAnswersAfterARestart(std::move(session), predict);
  EXPECT_EQ(MemorySize("arm"), 302u);
}

// A client that reports another previous state than the one it sent (a robot that re-estimated
// where it was) made another transition than the agent's episode holds: it is learned as
// reported, the one the log stores, so the live model is the one a restart replays.
TEST_F(SessionManagerTest, AReportedPreviousStateOtherThanTheOneSentIsLearnedAsReported) {
  v1::CreateSessionRequest create;
  create.set_name("arm");
  *create.mutable_options() = PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
  absl::StatusOr<std::shared_ptr<Session>> created = manager_->Create(FromProto(create));
  ASSERT_TRUE(created.ok()) << created.status();
  std::shared_ptr<Session> session = *created;
  Ingest(*session, 300);

  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  double state[2] = {2.0, 1.0};
  const double sent[2] = {state[0], state[1]};
  ControlAnswer response;
  ASSERT_TRUE(
      session
          ->Control("c:robot", FromProto(PendulumStartRequest("arm", "robot", 1, state)), &response)
          .ok());
  // The answered action, echoed, but from a corrected state.
  v1::ControlRequest step = PendulumStepRequest(dynamics, 2, response.action, state);
  step.set_previous_state(0, sent[0] + 0.05);
  ASSERT_TRUE(session->Control("c:robot", FromProto(step), &response).ok());
  step = PendulumStepRequest(dynamics, 3, response.action, state);
  step.set_truncated(true);
  ASSERT_TRUE(session->Control("c:robot", FromProto(step), &response).ok());

  v1::PredictRequest predict;
  for (const double angle : {sent[0], sent[0] + 0.05}) {
    for (int action = 0; action < 3; ++action) {
      v1::PredictQuery* q = predict.add_queries();
      q->add_state(angle);
      q->add_state(sent[1]);
      q->set_action(action);
    }
  }
  ExpectTheSameAnswersAfterARestart(std::move(session), predict);
  EXPECT_EQ(MemorySize("arm"), 302u);
}

// ---- Integrity: quarantine and the corruption test ----

// Runs `sql` on the database at `path` with SQLite itself, behind the store's back.
void ExecRaw(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
      << sql << ": " << (error ? error : "");
  sqlite3_free(error);
  sqlite3_close(db);
}

// A damaged session does not stop the others: it answers DATA_LOSS naming what was found, keeps
// its name, stays as it is in the store, and a restored snapshot serves it again.
TEST_F(SessionManagerTest, ADamagedSessionIsQuarantinedAndTheOthersServe) {
  std::shared_ptr<Session> damaged = Create("damaged"), sound = Create("sound");
  ASSERT_TRUE(IngestBatch(*damaged, 1, 20).ok());
  ASSERT_TRUE(IngestBatch(*sound, 1, 20).ok());
  v1::CreateSnapshotRequest snapshot;
  snapshot.set_name("good");
  ToProto(Ref("damaged"), snapshot.mutable_session());
  ASSERT_TRUE(manager_->CreateSnapshot(FromProto(snapshot)).ok());
  ASSERT_TRUE(manager_->CheckpointAll().ok());
  const int64_t id = damaged->id();
  damaged.reset();
  sound.reset();
  Close();
  ExecRaw(dir_ + "/dynamem.db",
          absl::StrCat("UPDATE checkpoints SET agent_state = x'00' WHERE session = ", id));
  Open();

  absl::StatusOr<std::shared_ptr<Session>> found = manager_->Find(Ref("damaged"));
  EXPECT_EQ(found.status().code(), absl::StatusCode::kDataLoss) << found.status();
  EXPECT_EQ(ReasonOf(found.status()), reason::kSessionQuarantined);
  EXPECT_THAT(found.status().message(), HasSubstr("checkpoints row"));
  EXPECT_EQ(ReasonOf(manager_->Find(SessionRef::WithId(static_cast<uint64_t>(id))).status()),
            reason::kSessionQuarantined);
  ASSERT_EQ(manager_->Quarantined().size(), 1u);
  EXPECT_EQ(manager_->Quarantined()[0].name, "damaged");
  EXPECT_TRUE(manager_->Find(Ref("sound")).ok());
  v1::CreateSessionRequest again;
  again.set_name("damaged");
  *again.mutable_options() = PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
  EXPECT_EQ(manager_->Create(FromProto(again)).status().code(), absl::StatusCode::kAlreadyExists);
  // Nothing of it was changed by the start: the next one finds it as damaged.
  Close();
  Open();
  EXPECT_EQ(manager_->Quarantined().size(), 1u);

  v1::RestoreSnapshotRequest restore;
  restore.set_snapshot("good");
  ToProto(Ref("damaged"), restore.mutable_replace());
  absl::StatusOr<std::shared_ptr<Session>> restored = manager_->RestoreSnapshot(FromProto(restore));
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ((*restored)->id(), id);
  EXPECT_TRUE(manager_->Quarantined().empty());
  EXPECT_TRUE(manager_->Find(Ref("damaged")).ok());
  restored->reset();
  Close();
  Open();
  EXPECT_TRUE(manager_->Quarantined().empty());
  EXPECT_TRUE(manager_->Find(Ref("damaged")).ok());
}

TEST_F(SessionManagerTest, AQuarantinedSessionCanBeDeleted) {
  std::shared_ptr<Session> session = Create("gone");
  ASSERT_TRUE(IngestBatch(*session, 1, 5).ok());
  const int64_t id = session->id();
  session.reset();
  Close();
  ExecRaw(dir_ + "/dynamem.db", absl::StrCat("UPDATE sessions SET options = x'' WHERE id = ", id));
  Open();
  ASSERT_EQ(manager_->Quarantined().size(), 1u);
  ASSERT_TRUE(manager_->Delete(Ref("gone")).ok());
  EXPECT_TRUE(manager_->Quarantined().empty());
  EXPECT_EQ(manager_->Find(Ref("gone")).status().code(), absl::StatusCode::kNotFound);
  Close();
  Open();
  EXPECT_TRUE(manager_->Quarantined().empty());
  EXPECT_TRUE(store_->Check()->empty());
}

// Repair keeps the log's readable prefix, drops the rest and the agent that learned from it, and
// serves the session again, across a restart too.
TEST_F(SessionManagerTest, RepairDropsWhatCannotBeReadAndServesTheSession) {
  std::shared_ptr<Session> session = Create("arm");
  ASSERT_TRUE(IngestBatch(*session, 1, 30).ok());
  ASSERT_TRUE(manager_->CheckpointAll().ok());
  const int64_t id = session->id();
  session.reset();
  EXPECT_EQ(manager_->Repair(Ref("arm")).status().code(), absl::StatusCode::kFailedPrecondition);
  Close();
  ExecRaw(
      dir_ + "/dynamem.db",
      absl::StrCat("UPDATE transitions SET reward = 7.5 WHERE session = ", id, " AND idx = 12"));
  Open();
  ASSERT_EQ(manager_->Quarantined().size(), 1u);
  absl::StatusOr<SessionManager::Repaired> repaired = manager_->Repair(Ref("arm"));
  ASSERT_TRUE(repaired.ok()) << repaired.status();
  EXPECT_EQ(repaired->report.kept_transitions, 12);
  EXPECT_EQ(repaired->report.dropped_transitions, 18);
  EXPECT_TRUE(repaired->report.dropped_checkpoint);
  EXPECT_EQ(repaired->report.dropped_watermarks, 1);
  EXPECT_THAT(repaired->finding, HasSubstr("log index 12"));
  EXPECT_TRUE(manager_->Quarantined().empty());
  EXPECT_EQ(MemorySize("arm"), 12u);
  ASSERT_TRUE(IngestBatch(*repaired->session, 2, 5).ok());  // it stores again
  repaired->session.reset();
  Close();
  Open();
  EXPECT_TRUE(manager_->Quarantined().empty());
  EXPECT_EQ(MemorySize("arm"), 17u);
  EXPECT_TRUE(store_->Check()->empty());
}

// What a store and its manager serve, every session and snapshot as bytes, by name; or how
// the read failed.
struct Served {
  absl::Status open;  // of the store or the manager: a refusal to start
  std::map<std::string, std::string> sessions, snapshots;
  std::set<std::string> damaged;      // quarantined or DATA_LOSS when read
  std::vector<std::string> findings;  // the open's and Check's
  std::vector<std::string> others;    // any other error: as silent as a changed answer
};

Served ReadEverything(const std::string& path, const std::map<std::string, int64_t>& ids) {
  Served served;
  StoreOptions options;
  options.path = path;
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(options);
  if (!store.ok()) {
    served.open = store.status();
    return served;
  }
  served.findings = (*store)->open_findings();
  absl::StatusOr<std::unique_ptr<SessionManager>> manager =
      SessionManager::Open(store->get(), SessionManagerOptions());
  if (!manager.ok()) {
    served.open = manager.status();
    return served;
  }
  std::set<int64_t> quarantined;
  for (const QuarantinedSession& q : (*manager)->Quarantined()) quarantined.insert(q.id);
  for (const auto& [name, id] : ids) {
    std::string bytes;
    // C++17 lambdas capture no structured binding (clang refuses it): name by an init-capture.
    const absl::Status exported = [&, &name = name]() -> absl::Status {
      absl::StatusOr<std::unique_ptr<SessionManager::ExportCursor>> cursor =
          (*manager)->BeginExport(Ref(name));
      if (!cursor.ok()) return cursor.status();
      v1::SessionHeader header;
      if (absl::Status s = ToProto((*cursor)->header(), &header); !s.ok()) return s;
      bytes = header.SerializeAsString() + (*cursor)->agent_state();
      for (;;) {
        absl::StatusOr<std::vector<Transition>> batch = (*cursor)->Next();
        if (!batch.ok()) return batch.status();
        if (batch->empty()) return absl::OkStatus();
        for (const Transition& t : *batch) {
          v1::Transition row;
          ToProto(t, &row);
          bytes += row.SerializeAsString();
        }
      }
    }();
    if (exported.ok()) {
      served.sessions[name] = bytes;
    } else if (absl::IsDataLoss(exported) || quarantined.count(id) > 0) {
      served.damaged.insert(name);
    } else {
      served.others.push_back(std::string(exported.message()));
    }
  }
  for (const std::shared_ptr<Session>& s : (*manager)->List()) {
    if (ids.count(s->name()) == 0) {
      served.others.push_back("a session of another name: " + s->name());
    }
  }
  absl::StatusOr<std::vector<SnapshotRecord>> snapshots = (*store)->ListSnapshots();
  if (absl::IsDataLoss(snapshots.status())) {
    served.damaged.insert("snapshots");
  } else if (!snapshots.ok()) {
    served.others.push_back(std::string(snapshots.status().message()));
  } else {
    for (const SnapshotRecord& listed : *snapshots) {
      absl::StatusOr<SnapshotRecord> r = (*store)->GetSnapshot(listed.name);
      std::string bytes;
      absl::Status read = r.status();
      if (r.ok()) {
        bytes = absl::StrCat(r->name, "|", r->session_name, "|", r->options, "|", r->agent_state,
                             "|", r->log_size, "|", r->created_unix_micros, "|");
        read = (*store)->ReadSnapshotLog(listed.name, [&](int64_t i, const Transition& t) {
          absl::StrAppend(&bytes, i, ":", t.action, ":", t.reward, ":", t.terminal, ":",
                          absl::StrJoin(t.state, ","), ":", absl::StrJoin(t.next_state, ","), ";");
          return absl::OkStatus();
        });
      }
      if (read.ok()) {
        served.snapshots[listed.name] = bytes;
      } else if (absl::IsDataLoss(read)) {
        served.damaged.insert("snapshot " + listed.name);
      } else {
        served.others.push_back(std::string(read.message()));
      }
    }
  }
  absl::StatusOr<std::vector<Finding>> findings = (*store)->Check();
  if (findings.ok()) {
    for (const Finding& f : *findings) served.findings.push_back(ToString(f));
  } else {
    served.others.push_back(std::string(findings.status().message()));
  }
  return served;
}

// At least 100 seeded single-bit flips in a database and its WAL (copied while the daemon's
// store was open, as after a crash): each is harmless (everything reads as in the reference),
// contained (the damaged session quarantined or DATA_LOSS, every other one served unchanged) or
// at least reported (a start refused, or a finding of the open or of Check); none changes an
// answer silently. DYNAMEM_FLIPS and DYNAMEM_FLIP_SEED run more or other flips.
TEST_F(SessionManagerTest, RandomBitFlipsInTheDatabaseAndItsWalAreNeverSilent) {
  std::map<std::string, int64_t> ids;
  for (const char* name : {"arm", "cart", "pole"}) ids[name] = Create(name)->id();
  for (const auto& [name, id] : ids) {
    absl::StatusOr<std::shared_ptr<Session>> s = manager_->Find(Ref(name));
    ASSERT_TRUE(IngestBatch(**s, 1, 60).ok());
  }
  ASSERT_TRUE(manager_->CheckpointAll().ok());
  v1::CreateSnapshotRequest snapshot;
  snapshot.set_name("first");
  ToProto(Ref("arm"), snapshot.mutable_session());
  ASSERT_TRUE(manager_->CreateSnapshot(FromProto(snapshot)).ok());
  Close();  // the first part in the main file
  Open();
  for (const auto& [name, id] : ids) {
    absl::StatusOr<std::shared_ptr<Session>> s = manager_->Find(Ref(name));
    ASSERT_TRUE(IngestBatch(**s, 2, 40).ok());
  }
  ASSERT_TRUE(manager_->CheckpointAll().ok());
  snapshot.set_name("second");
  ToProto(Ref("pole"), snapshot.mutable_session());
  ASSERT_TRUE(manager_->CreateSnapshot(FromProto(snapshot)).ok());
  ASSERT_TRUE(store_->Flush().ok());
  // The image of a crash: the files as they are while the store is open, the rest in the WAL.
  const std::string image = dir_ + "/image";
  std::filesystem::create_directories(image);
  for (const char* suffix : {"", "-wal", ".marks"}) {
    std::filesystem::copy_file(dir_ + "/dynamem.db" + suffix, image + "/dynamem.db" + suffix);
  }
  ASSERT_GT(std::filesystem::file_size(image + "/dynamem.db-wal"), 0u);
  Close();

  const auto trial_copy = [&](const std::string& to) {
    std::filesystem::remove_all(to);
    std::filesystem::copy(image, to);
    return to + "/dynamem.db";
  };
  const Served reference = ReadEverything(trial_copy(dir_ + "/reference"), ids);
  ASSERT_TRUE(reference.open.ok()) << reference.open;
  ASSERT_EQ(reference.sessions.size(), 3u);
  ASSERT_EQ(reference.snapshots.size(), 2u);
  ASSERT_TRUE(reference.findings.empty()) << reference.findings[0];
  ASSERT_TRUE(reference.others.empty()) << reference.others[0];

  const char* flips_env = std::getenv("DYNAMEM_FLIPS");
  const char* seed_env = std::getenv("DYNAMEM_FLIP_SEED");
  const int flips = flips_env != nullptr ? std::atoi(flips_env) : 120;
  const uint64_t seed = seed_env != nullptr ? std::strtoull(seed_env, nullptr, 10) : 15;
  std::mt19937_64 random(seed);
  int harmless = 0, contained = 0, reported = 0, refused = 0, silent = 0;
  for (int flip = 0; flip < flips; ++flip) {
    const std::string db = trial_copy(dir_ + "/trial");
    const std::string file = db + (flip % 2 == 0 ? "" : "-wal");
    const uint64_t size = std::filesystem::file_size(file);
    const uint64_t byte = std::uniform_int_distribution<uint64_t>(0, size - 1)(random);
    const int bit = std::uniform_int_distribution<int>(0, 7)(random);
    {
      std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
      f.seekg(static_cast<std::streamoff>(byte));
      char c = 0;
      f.get(c);
      c = static_cast<char>(c ^ (1 << bit));
      f.seekp(static_cast<std::streamoff>(byte));
      f.put(c);
    }
    const std::string where =
        absl::StrCat("flip ", flip, " (seed ", seed, "): ", file, " byte ", byte, " bit ", bit);
    const Served trial = ReadEverything(db, ids);
    if (!trial.open.ok()) {
      ++refused;
      continue;
    }
    // Every session and snapshot reads as in the reference or is reported damaged.
    bool changed = !trial.others.empty();
    for (const auto& [name, bytes] : trial.sessions)
      changed |= bytes != reference.sessions.at(name);
    for (const auto& [name, bytes] : trial.snapshots) {
      changed |= reference.snapshots.count(name) == 0 || bytes != reference.snapshots.at(name);
    }
    for (const auto& [name, bytes] : reference.snapshots) {
      changed |= trial.snapshots.count(name) == 0 && trial.damaged.count("snapshot " + name) == 0 &&
                 trial.damaged.count("snapshots") == 0;
    }
    if (changed && trial.findings.empty()) {
      ++silent;
      ADD_FAILURE() << where << ": an answer changed silently"
                    << (trial.others.empty() ? "" : ": " + trial.others[0]);
    } else if (changed) {
      ++reported;
    } else if (!trial.damaged.empty()) {
      ++contained;
    } else if (!trial.findings.empty()) {
      ++reported;
    } else {
      ++harmless;
    }
  }
  std::cout << "corruption: " << flips << " flips (seed " << seed << "): " << harmless
            << " harmless, " << contained << " contained (quarantined or DATA_LOSS), " << reported
            << " reported (a finding at open or by Check), " << refused << " refused at start, "
            << silent << " silent" << std::endl;
  EXPECT_EQ(silent, 0);
}

// ---- Compaction ----

// The one integer `sql` selects from the database at `path`, read with SQLite itself.
int64_t QueryRaw(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
  EXPECT_EQ(sqlite3_step(stmt), SQLITE_ROW) << sql;
  const int64_t value = sqlite3_column_int64(stmt, 0);
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return value;
}

// 20,000 transitions into a memory of capacity 1000, checkpointed every 2,000: the disk keeps
// the live window (and what one interval adds), and a restart, a snapshot's restore and the
// brute-force FIFO (exact repeats not stored again) all hold the same memory. A tenth of the
// transitions repeat one learned 500 back (in the memory), 990 back (in it when repeated, gone
// from the memory and the disk soon after) or 1500 back (gone: stored again).
TEST_F(SessionManagerTest, ACompactedLogKeepsTheLiveWindowAndRestartsToTheSameMemory) {
  constexpr int kCapacity = 1000, kTotal = 20000, kBatch = 500, kInterval = 2000;
  v1::CreateSessionRequest create;
  create.set_name("capped");
  *create.mutable_options() = PendulumSession(v1::ALGORITHM_DYNA);
  create.mutable_options()->mutable_model()->set_capacity(kCapacity);
  absl::StatusOr<std::shared_ptr<Session>> created = manager_->Create(FromProto(create));
  ASSERT_TRUE(created.ok()) << created.status();
  std::shared_ptr<Session> session = *created;

  std::vector<Transition> all = FromProto([] {
    google::protobuf::RepeatedPtrField<v1::Transition> rows;
    for (v1::Transition& t : PendulumTransitions(kTotal, 11)) *rows.Add() = std::move(t);
    return rows;
  }());
  for (int i = 1600; i < kTotal; ++i) {
    if (i % 10 == 3) all[i] = all[i - 500];
    if (i % 10 == 6) all[i] = all[i - 990];
    if (i % 10 == 9) all[i] = all[i - 1500];
  }
  // The brute-force memory: a FIFO of the stored transitions, a transition identical to one it
  // holds not stored again.
  std::deque<Transition> fifo;
  int64_t repeats = 0;
  const auto same = [](const Transition& a, const Transition& b) {
    return a.state == b.state && a.action == b.action && a.reward == b.reward &&
           a.next_state == b.next_state;
  };
  for (const Transition& t : all) {
    if (std::any_of(fifo.begin(), fifo.end(), [&](const Transition& f) { return same(f, t); })) {
      ++repeats;
      continue;
    }
    fifo.push_back(t);
    if (fifo.size() > kCapacity) fifo.pop_front();
  }
  ASSERT_GT(repeats, 1000);

  const std::string db = dir_ + "/dynamem.db";
  const std::string rows_held =
      absl::StrCat("SELECT count(*) FROM transitions WHERE session = ", session->id());
  int64_t most_held = 0;
  for (int first = 0; first < kTotal; first += kBatch) {
    std::vector<Transition> batch(all.begin() + first, all.begin() + first + kBatch);
    absl::Notification durable;
    absl::Status committed;
    ASSERT_TRUE(session
                    ->Ingest("i:logger", first / kBatch + 1, std::move(batch),
                             [&](absl::Status s, uint64_t) {
                               committed = s;
                               durable.Notify();
                             })
                    .ok());
    durable.WaitForNotification();
    ASSERT_TRUE(committed.ok()) << committed;
    if ((first + kBatch) % kInterval == 0) {
      most_held = std::max(most_held, QueryRaw(db, rows_held));
      ASSERT_TRUE(manager_->CheckpointAll().ok());
      // The memory's window: its 1000 transitions and the repeats among them.
      EXPECT_LE(QueryRaw(db, rows_held), kCapacity * 3 / 2) << "after " << first + kBatch;
    }
  }
  // Before a checkpoint, what one interval added besides.
  EXPECT_LE(most_held, kCapacity * 3 / 2 + kInterval);
  const int64_t held = QueryRaw(db, rows_held);
  EXPECT_GE(held, kCapacity);

  const auto expect_memory = [&](Session& s, absl::string_view what) {
    SCOPED_TRACE(what);
    const auto samples = s.MemorySamples();
    ASSERT_EQ(samples.size(), fifo.size());
    for (size_t i = 0; i < samples.size(); ++i) {
      const Transition& t = fifo[i];
      const std::vector<double> input = {t.state[0], t.state[1], -3.0 + 3.0 * t.action};
      const std::vector<double> output = {t.next_state[0], t.next_state[1], t.reward};
      ASSERT_EQ(samples[i].first, input) << "sample " << i;
      ASSERT_EQ(samples[i].second, output) << "sample " << i;
    }
    const SessionStats stats = s.Stats();
    EXPECT_EQ(stats.repeats, static_cast<uint64_t>(repeats));
    EXPECT_EQ(stats.logged_transitions, static_cast<uint64_t>(kTotal));
  };
  expect_memory(*session, "live");
  ASSERT_TRUE(manager_->CreateSnapshot({Ref("capped"), "window", ""}).ok());

  session.reset();
  Close();
  Open();
  absl::StatusOr<std::shared_ptr<Session>> reloaded = manager_->Find(Ref("capped"));
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  expect_memory(**reloaded, "restarted");
  absl::StatusOr<std::vector<Finding>> findings = store_->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  EXPECT_TRUE(findings->empty()) << ToString(findings->front());

  SnapshotRestore restore;
  restore.snapshot = "window";
  restore.target = SnapshotRestore::Target::kNewSession;
  restore.new_session = "restored";
  absl::StatusOr<std::shared_ptr<Session>> restored = manager_->RestoreSnapshot(restore);
  ASSERT_TRUE(restored.ok()) << restored.status();
  expect_memory(**restored, "restored");
  EXPECT_EQ(QueryRaw(db, absl::StrCat("SELECT count(*) FROM transitions WHERE session = ",
                                      (*restored)->id())),
            held);

  // An export holds the rows on disk, numbered from 0.
  absl::StatusOr<std::unique_ptr<SessionManager::ExportCursor>> cursor =
      manager_->BeginExport(Ref("capped"));
  ASSERT_TRUE(cursor.ok()) << cursor.status();
  EXPECT_EQ((*cursor)->header().logged_transitions, static_cast<uint64_t>(held));
  size_t exported = 0;
  for (;;) {
    absl::StatusOr<std::vector<Transition>> batch = (*cursor)->Next();
    ASSERT_TRUE(batch.ok()) << batch.status();
    if (batch->empty()) break;
    for (const Transition& t : *batch) {
      EXPECT_TRUE(same(t, all[kTotal - held + exported])) << "exported row " << exported;
      ++exported;
    }
  }
  EXPECT_EQ(exported, static_cast<size_t>(held));
}

}  // namespace
}  // namespace dynamem::server

namespace dynamem::server {
namespace {

NewSession NewPendulum(const std::string& name, v1::Algorithm algorithm, uint64_t capacity = 0,
                       const std::string& request_id = "") {
  v1::SessionOptions options = PendulumSession(algorithm);
  options.mutable_model()->set_capacity(capacity);
  return {name, options.SerializeAsString(), request_id};
}

// Session::PlannedBytes against the estimate of the session built and filled: with and without
// an agent, lead-ins and a capacity, made empty and restored with a log.
TEST_F(SessionManagerTest, ThePlannedBytesAreWhatTheBuiltSessionEstimates) {
  int made = 0;
  for (const v1::Algorithm algorithm : {v1::ALGORITHM_NONE, v1::ALGORITHM_SARSA,
                                        v1::ALGORITHM_PRIORITIZED_SWEEPING, v1::ALGORITHM_DYNA}) {
    for (const uint64_t capacity : {uint64_t{0}, uint64_t{150}}) {
      const std::string name = absl::StrCat("s", made++);
      absl::StatusOr<std::shared_ptr<Session>> session =
          manager_->Create(NewPendulum(name, algorithm, capacity));
      ASSERT_TRUE(session.ok()) << session.status();
      EXPECT_EQ(*Session::PlannedBytes((*session)->options(), 0), (*session)->estimated_bytes());
      Ingest(**session, 400);
      ASSERT_TRUE(manager_->CreateSnapshot({Ref(name), name + "-snap", ""}).ok());
      SnapshotRestore restore;
      restore.snapshot = name + "-snap";
      restore.target = SnapshotRestore::Target::kNewSession;
      restore.new_session = name + "-restored";
      absl::StatusOr<std::shared_ptr<Session>> restored = manager_->RestoreSnapshot(restore);
      ASSERT_TRUE(restored.ok()) << restored.status();
      EXPECT_GT((*restored)->estimated_bytes(), *Session::PlannedBytes((*session)->options(), 0));
      EXPECT_EQ(*Session::PlannedBytes((*restored)->options(), 400), (*restored)->estimated_bytes())
          << name;
      EXPECT_EQ((*restored)->estimated_bytes(), (*session)->estimated_bytes()) << name;
    }
  }
}

// Creates racing for a budget that holds two of them (and the weights of one once more, for a
// checkpoint): no more than two are made, every other is refused for the budget, and the
// sessions made stay within it.
TEST_F(SessionManagerTest, ConcurrentCreatesCannotEachPassTheBudgetAlone) {
  const uint64_t one =
      *Session::PlannedBytes(NewPendulum("x", v1::ALGORITHM_SARSA).options, /*samples=*/0);
  const uint64_t weights =
      *Session::PlannedWeightBytes(NewPendulum("x", v1::ALGORITHM_SARSA).options);
  Close();
  manager_options_.memory_budget_bytes = 2 * one + weights + one / 2;
  Open();
  constexpr int kCalls = 8;
  std::vector<absl::Status> answers(kCalls);
  std::vector<std::thread> threads;
  for (int i = 0; i < kCalls; ++i) {
    threads.emplace_back([&, i] {
      answers[i] =
          manager_->Create(NewPendulum(absl::StrCat("s", i), v1::ALGORITHM_SARSA)).status();
    });
  }
  for (std::thread& t : threads) t.join();
  int made = 0;
  for (const absl::Status& answer : answers) {
    if (answer.ok()) {
      ++made;
      continue;
    }
    EXPECT_TRUE(absl::IsResourceExhausted(answer)) << answer;
    EXPECT_EQ(ReasonOf(answer), reason::kMemoryBudgetExceeded) << answer;
  }
  EXPECT_EQ(made, 2);
  EXPECT_EQ(manager_->List().size(), 2u);
  EXPECT_LE(manager_->EstimatedBytes(), manager_options_.memory_budget_bytes);
}

// A restore over a session counts the snapshot's session in place of the one it replaces: a
// larger one past the budget is refused and the session left as it was; one of the same size
// is restored at the budget.
TEST_F(SessionManagerTest, ARestoreThatReplacesIsHeldToTheMemoryBudget) {
  ASSERT_TRUE(manager_->Create(NewPendulum("small", v1::ALGORITHM_NONE)).ok());
  absl::StatusOr<std::shared_ptr<Session>> large =
      manager_->Create(NewPendulum("large", v1::ALGORITHM_SARSA));
  ASSERT_TRUE(large.ok()) << large.status();
  Ingest(**large, 50);
  ASSERT_TRUE(manager_->CreateSnapshot({Ref("large"), "large-snap", ""}).ok());
  large->reset();
  Close();
  Open();
  // The sessions and the weights of the larger once more (for a checkpoint).
  const uint64_t held = manager_->EstimatedBytes();
  const uint64_t budget = held + (*manager_->Find(Ref("large")))->weight_bytes();
  Close();
  manager_options_.memory_budget_bytes = budget;
  Open();
  SnapshotRestore restore;
  restore.snapshot = "large-snap";
  restore.target = SnapshotRestore::Target::kReplace;
  restore.replace = Ref("small");
  const absl::Status refused = manager_->RestoreSnapshot(restore).status();
  EXPECT_TRUE(absl::IsResourceExhausted(refused)) << refused;
  EXPECT_EQ(ReasonOf(refused), reason::kMemoryBudgetExceeded);
  EXPECT_THAT(refused.message(), HasSubstr("'small' is not replaced"));
  absl::StatusOr<std::shared_ptr<Session>> small = manager_->Find(Ref("small"));
  ASSERT_TRUE(small.ok()) << small.status();
  EXPECT_EQ((*small)->options(),
            ChooseNewOptions(NewPendulum("small", v1::ALGORITHM_NONE).options, {})->bytes);
  EXPECT_EQ(manager_->EstimatedBytes(), held);
  restore.replace = Ref("large");
  absl::StatusOr<std::shared_ptr<Session>> restored = manager_->RestoreSnapshot(restore);
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ(manager_->EstimatedBytes(), held);
}

// One request_id in creates racing with other names: one is made, every other answer is
// REQUEST_ID_REUSED (never the store's own constraint). With the same name: every answer is the
// session made, or ABORTED (REQUEST_IN_PROGRESS) with a retry delay while it is being made.
TEST_F(SessionManagerTest, ConcurrentCreatesWithOneRequestIdGetOneSessionAndTheRightAnswers) {
  constexpr int kCalls = 8;
  for (const bool same_name : {false, true}) {
    const std::string request_id = same_name ? "same-name" : "other-names";
    std::vector<absl::StatusOr<std::shared_ptr<Session>>> answers(kCalls);
    std::vector<std::thread> threads;
    for (int i = 0; i < kCalls; ++i) {
      const std::string name = same_name ? "one" : absl::StrCat("n", i);
      threads.emplace_back([&, i, name] {
        answers[i] =
            manager_->Create(NewPendulum(name, v1::ALGORITHM_PRIORITIZED_SWEEPING, 0, request_id));
      });
    }
    for (std::thread& t : threads) t.join();
    std::set<int64_t> made;
    for (const auto& answer : answers) {
      if (answer.ok()) {
        made.insert((*answer)->id());
        continue;
      }
      const absl::Status& s = answer.status();
      EXPECT_THAT(s.message(), ::testing::Not(HasSubstr("sqlite"))) << s;
      if (same_name) {
        EXPECT_TRUE(absl::IsAborted(s)) << s;
        EXPECT_EQ(ReasonOf(s), reason::kRequestInProgress) << s;
        EXPECT_TRUE(RetryDelayOf(s).has_value()) << s;
      } else {
        EXPECT_TRUE(absl::IsInvalidArgument(s)) << s;
        EXPECT_EQ(ReasonOf(s), reason::kRequestIdReused) << s;
        EXPECT_EQ(FieldOf(s), "request_id") << s;
      }
    }
    EXPECT_EQ(made.size(), 1u);
    // Once made, a retry is answered with it.
    absl::StatusOr<std::shared_ptr<Session>> retry = manager_->Create(NewPendulum(
        same_name ? "one" : "n-late", v1::ALGORITHM_PRIORITIZED_SWEEPING, 0, request_id));
    if (same_name) {
      ASSERT_TRUE(retry.ok()) << retry.status();
      EXPECT_EQ((*retry)->id(), *made.begin());
    } else {
      EXPECT_EQ(ReasonOf(retry.status()), reason::kRequestIdReused) << retry.status();
    }
  }
  EXPECT_EQ(manager_->List().size(), 2u);
}

// The first chunk of an import of `n` transitions of a session of `options` (not yet chosen).
v1::SessionChunk ImportHeader(const std::string& name, const v1::SessionOptions& options,
                              uint64_t n) {
  v1::SessionChunk chunk;
  v1::SessionHeader* header = chunk.mutable_header();
  header->set_format_version(1);
  header->set_name(name);
  *header->mutable_options() = options;
  header->set_logged_transitions(n);
  return chunk;
}

v1::SessionChunk TransitionsChunk(const std::vector<v1::Transition>& transitions) {
  v1::SessionChunk chunk;
  for (const v1::Transition& t : transitions) *chunk.mutable_transitions()->add_transitions() = t;
  return chunk;
}

// A transition that Ingest would refuse is refused as its chunk arrives, naming the chunk and
// the transition's field, not the agent state.
TEST_F(SessionManagerTest, AnImportNamesTheChunkAndTheFieldOfABadTransition) {
  const v1::SessionOptions options = PendulumSession(v1::ALGORITHM_SARSA);
  ImportStream stream(manager_.get());
  ASSERT_TRUE(stream.Add(ImportHeader("imported", options, 20)).ok());
  ASSERT_TRUE(stream.Add(TransitionsChunk(PendulumTransitions(10, 3))).ok());
  std::vector<v1::Transition> bad = PendulumTransitions(10, 4);
  bad[3].set_action(7);
  const absl::Status refused = stream.Add(TransitionsChunk(bad));
  EXPECT_TRUE(absl::IsInvalidArgument(refused)) << refused;
  EXPECT_THAT(refused.message(), HasSubstr("chunk 2: transitions[3].action must be an action"));
  EXPECT_EQ(FieldOf(refused), "transitions[3].action");
  bad = PendulumTransitions(10, 4);
  bad[5].mutable_state()->Set(1, std::nan(""));
  const absl::Status not_finite = stream.Add(TransitionsChunk(bad));
  EXPECT_THAT(not_finite.message(), HasSubstr("chunk 3: transitions[5].state[1] must be finite"));
  EXPECT_EQ(FieldOf(not_finite), "transitions[5].state[1]");
  EXPECT_TRUE(manager_->List().empty());
}

// An import is stored as a create would store its options: every default chosen written out,
// which its export then carries.
TEST_F(SessionManagerTest, AnImportStoresItsOptionsWithTheDefaultsChosen) {
  v1::SessionOptions options = PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
  options.mutable_agent()->clear_tile_coding();  // the daemon chooses the tiles
  const std::string chosen = ChooseNewOptions(options.SerializeAsString(), {})->bytes;
  ASSERT_NE(chosen, options.SerializeAsString()) << "the options leave nothing to choose";
  ImportStream stream(manager_.get());
  ASSERT_TRUE(stream.Add(ImportHeader("imported", options, 30)).ok());
  ASSERT_TRUE(stream.Add(TransitionsChunk(PendulumTransitions(30, 3))).ok());
  absl::StatusOr<std::shared_ptr<Session>> imported = stream.Finish();
  ASSERT_TRUE(imported.ok()) << imported.status();
  EXPECT_EQ((*imported)->options(), chosen);
  {  // a cursor holds the session's log against compaction: it ends before the manager does
    absl::StatusOr<std::unique_ptr<SessionManager::ExportCursor>> exported =
        manager_->BeginExport(Ref("imported"));
    ASSERT_TRUE(exported.ok()) << exported.status();
    EXPECT_EQ((*exported)->header().options, chosen);
  }
  Close();
  Open();
  EXPECT_EQ((*manager_->Find(Ref("imported")))->options(), chosen);
}

// An import whose transitions pass the memory budget is refused at the chunk that takes it
// past, before the rest is sent and held; nothing of it is stored.
TEST_F(SessionManagerTest, AnImportPastTheBudgetIsRefusedAsItsTransitionsArrive) {
  const v1::SessionOptions options = PendulumSession(v1::ALGORITHM_NONE);
  const std::string stored = options.SerializeAsString();
  // Room for 250 transitions: the refusal comes with the third chunk of 100.
  const uint64_t per_row = *Session::PlannedBytes(stored, 1);
  Close();
  manager_options_.memory_budget_bytes = *Session::PlannedBytes(stored, 250) + per_row / 2;
  Open();
  ImportStream stream(manager_.get());
  ASSERT_TRUE(stream.Add(ImportHeader("imported", options, 100000)).ok());
  int accepted = 0;
  absl::Status refused;
  while (refused.ok() && accepted < 1000) {
    refused = stream.Add(TransitionsChunk(PendulumTransitions(100, 10 + accepted)));
    if (refused.ok()) ++accepted;
  }
  EXPECT_EQ(accepted, 2);
  EXPECT_TRUE(absl::IsResourceExhausted(refused)) << refused;
  EXPECT_EQ(ReasonOf(refused), reason::kMemoryBudgetExceeded);
  EXPECT_THAT(refused.message(), HasSubstr("'imported' is not imported"));
  EXPECT_TRUE(manager_->List().empty());
}

}  // namespace
}  // namespace dynamem::server
