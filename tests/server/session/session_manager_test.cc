// SessionManager and Session over a real Store in a temporary folder, in process: what the
// service tests cannot time or provoke, such as a Control step answered but not yet learned when
// its session is replaced (the service's WorkQueue makes it a moment later), or a full disk at
// a checkpoint.
#include "server/session/session_manager.h"

#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <filesystem>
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
#include "tests/testing/files.h"
#include "tests/testing/manager_test.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/sqlite_query.h"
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

class SessionManagerTest : public dynamem::testing::ManagerTest {
 protected:
  SessionManagerTest() : ManagerTest("session_manager_test") {}
  void SetUp() override {
    vfs_ = &testing::FaultVfs::Install();  // disarmed: a plain disk until a test arms it
    Open();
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

  testing::FaultVfs* vfs_ = nullptr;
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
  old->LearnPending();  // as the service's WorkQueue would, after the answer was written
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

// Session `name` as its export streams it (header, agent state, transitions), as bytes.
absl::StatusOr<std::string> ExportedBytes(SessionManager& manager, const std::string& name) {
  absl::StatusOr<std::unique_ptr<SessionManager::ExportCursor>> cursor =
      manager.BeginExport(Ref(name));
  if (!cursor.ok()) return cursor.status();
  v1::SessionHeader header;
  if (absl::Status s = ToProto((*cursor)->header(), &header); !s.ok()) return s;
  std::string bytes = header.SerializeAsString() + (*cursor)->agent_state();
  for (;;) {
    absl::StatusOr<std::vector<Transition>> batch = (*cursor)->Next();
    if (!batch.ok()) return batch.status();
    if (batch->empty()) return bytes;
    for (const Transition& t : *batch) {
      v1::Transition row;
      ToProto(t, &row);
      bytes += row.SerializeAsString();
    }
  }
}

// Snapshot `name` of `store`, its record and its log, as bytes.
absl::StatusOr<std::string> SnapshotBytes(Store& store, const std::string& name) {
  absl::StatusOr<SnapshotRecord> r = store.GetSnapshot(name);
  if (!r.ok()) return r.status();
  std::string bytes =
      absl::StrCat(r->name, "|", r->session_name, "|", r->options, "|", r->agent_state, "|",
                   r->log_size, "|", r->created_unix_micros, "|");
  const absl::Status read = store.ReadSnapshotLog(name, [&](int64_t i, const Transition& t) {
    absl::StrAppend(&bytes, i, ":", t.action, ":", t.reward, ":", t.terminal, ":",
                    absl::StrJoin(t.state, ","), ":", absl::StrJoin(t.next_state, ","), ";");
    return absl::OkStatus();
  });
  if (!read.ok()) return read;
  return bytes;
}

// The sessions `ids` names, into `served`: served, damaged (DATA_LOSS or quarantined) or
// another error, and any session of another name.
void ReadSessions(SessionManager& manager, const std::map<std::string, int64_t>& ids,
                  Served* served) {
  std::set<int64_t> quarantined;
  for (const QuarantinedSession& q : manager.Quarantined()) quarantined.insert(q.id);
  for (const auto& [name, id] : ids) {
    const absl::StatusOr<std::string> bytes = ExportedBytes(manager, name);
    if (bytes.ok()) {
      served->sessions[name] = *bytes;
    } else if (absl::IsDataLoss(bytes.status()) || quarantined.count(id) > 0) {
      served->damaged.insert(name);
    } else {
      served->others.push_back(std::string(bytes.status().message()));
    }
  }
  for (const std::shared_ptr<Session>& s : manager.List()) {
    if (ids.count(s->name()) == 0) {
      served->others.push_back("a session of another name: " + s->name());
    }
  }
}

// Every snapshot `store` lists, into `served`: served, damaged (DATA_LOSS, of the list or of
// the snapshot) or another error.
void ReadSnapshots(Store& store, Served* served) {
  absl::StatusOr<std::vector<SnapshotRecord>> snapshots = store.ListSnapshots();
  if (absl::IsDataLoss(snapshots.status())) {
    served->damaged.insert("snapshots");
    return;
  }
  if (!snapshots.ok()) {
    served->others.push_back(std::string(snapshots.status().message()));
    return;
  }
  for (const SnapshotRecord& listed : *snapshots) {
    const absl::StatusOr<std::string> bytes = SnapshotBytes(store, listed.name);
    if (bytes.ok()) {
      served->snapshots[listed.name] = *bytes;
    } else if (absl::IsDataLoss(bytes.status())) {
      served->damaged.insert("snapshot " + listed.name);
    } else {
      served->others.push_back(std::string(bytes.status().message()));
    }
  }
}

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
  ReadSessions(**manager, ids, &served);
  ReadSnapshots(**store, &served);
  absl::StatusOr<std::vector<Finding>> findings = (*store)->Check();
  if (findings.ok()) {
    for (const Finding& f : *findings) served.findings.push_back(ToString(f));
  } else {
    served.others.push_back(std::string(findings.status().message()));
  }
  return served;
}

// Whether `trial` answers other than `reference` where it reports no damage: a session or
// snapshot that reads differently, one gone unreported, or any other error.
bool Changed(const Served& trial, const Served& reference) {
  bool changed = !trial.others.empty();
  for (const auto& [name, bytes] : trial.sessions) changed |= bytes != reference.sessions.at(name);
  for (const auto& [name, bytes] : trial.snapshots) {
    changed |= reference.snapshots.count(name) == 0 || bytes != reference.snapshots.at(name);
  }
  for (const auto& [name, bytes] : reference.snapshots) {
    changed |= trial.snapshots.count(name) == 0 && trial.damaged.count("snapshot " + name) == 0 &&
               trial.damaged.count("snapshots") == 0;
  }
  return changed;
}

// What the flips did, counted.
struct FlipOutcomes {
  int harmless = 0, contained = 0, reported = 0, refused = 0, silent = 0;
};

class BitFlipTest : public SessionManagerTest {
 protected:
  // Sessions arm, cart and pole with two checkpointed parts (the first in the main file) and a
  // snapshot after each; the files copied to image_ as they are while the store is open (as
  // after a crash: the rest in the WAL). The sessions' ids by name into `ids`.
  void WriteACrashImage(std::map<std::string, int64_t>* ids) {
    for (const char* name : {"arm", "cart", "pole"}) (*ids)[name] = Create(name)->id();
    for (const auto& [name, id] : *ids) {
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
    for (const auto& [name, id] : *ids) {
      absl::StatusOr<std::shared_ptr<Session>> s = manager_->Find(Ref(name));
      ASSERT_TRUE(IngestBatch(**s, 2, 40).ok());
    }
    ASSERT_TRUE(manager_->CheckpointAll().ok());
    snapshot.set_name("second");
    ToProto(Ref("pole"), snapshot.mutable_session());
    ASSERT_TRUE(manager_->CreateSnapshot(FromProto(snapshot)).ok());
    ASSERT_TRUE(store_->Flush().ok());
    image_ = dir_ + "/image";
    std::filesystem::create_directories(image_);
    for (const char* suffix : {"", "-wal", ".marks"}) {
      std::filesystem::copy_file(dir_ + "/dynamem.db" + suffix, image_ + "/dynamem.db" + suffix);
    }
    ASSERT_GT(std::filesystem::file_size(image_ + "/dynamem.db-wal"), 0u);
    Close();
  }

  // A fresh copy of the image in `to`: its database's path.
  std::string TrialCopy(const std::string& to) {
    std::filesystem::remove_all(to);
    std::filesystem::copy(image_, to);
    return to + "/dynamem.db";
  }

  // Flip `flip` (drawn from `random`, of `seed`): one bit of a copy of the database (even
  // flips) or of its WAL (odd ones); reads everything and counts what it did into `outcomes`,
  // a failure when an answer changed silently.
  void Trial(int flip, uint64_t seed, std::mt19937_64& random, const Served& reference,
             const std::map<std::string, int64_t>& ids, FlipOutcomes* outcomes) {
    const std::string db = TrialCopy(dir_ + "/trial");
    const std::string file = db + (flip % 2 == 0 ? "" : "-wal");
    const uint64_t size = std::filesystem::file_size(file);
    const uint64_t byte = std::uniform_int_distribution<uint64_t>(0, size - 1)(random);
    const int bit = std::uniform_int_distribution<int>(0, 7)(random);
    ::dynamem::testing::FlipBit(file, byte, bit);
    const std::string where =
        absl::StrCat("flip ", flip, " (seed ", seed, "): ", file, " byte ", byte, " bit ", bit);
    const Served trial = ReadEverything(db, ids);
    if (!trial.open.ok()) {
      ++outcomes->refused;
      return;
    }
    // Every session and snapshot reads as in the reference or is reported damaged.
    const bool changed = Changed(trial, reference);
    if (changed && trial.findings.empty()) {
      ++outcomes->silent;
      ADD_FAILURE() << where << ": an answer changed silently"
                    << (trial.others.empty() ? "" : ": " + trial.others[0]);
    } else if (changed) {
      ++outcomes->reported;
    } else if (!trial.damaged.empty()) {
      ++outcomes->contained;
    } else if (!trial.findings.empty()) {
      ++outcomes->reported;
    } else {
      ++outcomes->harmless;
    }
  }

  std::string image_;
};

// At least 100 seeded single-bit flips in a database and its WAL (copied while the daemon's
// store was open, as after a crash): each is harmless (everything reads as in the reference),
// contained (the damaged session quarantined or DATA_LOSS, every other one served unchanged) or
// at least reported (a start refused, or a finding of the open or of Check); none changes an
// answer silently. DYNAMEM_FLIPS and DYNAMEM_FLIP_SEED run more or other flips.
TEST_F(BitFlipTest, RandomBitFlipsInTheDatabaseAndItsWalAreNeverSilent) {
  std::map<std::string, int64_t> ids;
  ASSERT_NO_FATAL_FAILURE(WriteACrashImage(&ids));
  const Served reference = ReadEverything(TrialCopy(dir_ + "/reference"), ids);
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
  FlipOutcomes o;
  for (int flip = 0; flip < flips; ++flip) Trial(flip, seed, random, reference, ids, &o);
  std::cout << "corruption: " << flips << " flips (seed " << seed << "): " << o.harmless
            << " harmless, " << o.contained << " contained (quarantined or DATA_LOSS), "
            << o.reported << " reported (a finding at open or by Check), " << o.refused
            << " refused at start, " << o.silent << " silent" << std::endl;
  EXPECT_EQ(o.silent, 0);
}

// ---- Compaction ----

constexpr int kCapacity = 1000, kTotal = 20000, kBatch = 500, kInterval = 2000;

// Whether two transitions are the same sample (the memory stores such a repeat once).
bool SameSample(const Transition& a, const Transition& b) {
  return a.state == b.state && a.action == b.action && a.reward == b.reward &&
         a.next_state == b.next_state;
}

// kTotal seeded pendulum transitions; from 1600 on, a tenth repeat one 500 back, a tenth one
// 990 back and a tenth one 1500 back.
std::vector<Transition> TransitionsWithRepeats() {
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
  return all;
}

// The brute-force memory: a FIFO of kCapacity of the stored transitions, a transition identical
// to one it holds not stored again (counted into `repeats`).
std::deque<Transition> BruteForceMemory(const std::vector<Transition>& all, int64_t* repeats) {
  std::deque<Transition> fifo;
  for (const Transition& t : all) {
    if (std::any_of(fifo.begin(), fifo.end(),
                    [&](const Transition& f) { return SameSample(f, t); })) {
      ++*repeats;
      continue;
    }
    fifo.push_back(t);
    if (fifo.size() > kCapacity) fifo.pop_front();
  }
  return fifo;
}

class CompactionTest : public SessionManagerTest {
 protected:
  // Ingests `all` into `session` in batches of kBatch, checkpointing every kInterval: after
  // each checkpoint the disk holds the memory's window (its transitions and the repeats among
  // them). The most rows held before a checkpoint into `most_held`.
  void IngestCheckpointing(Session& session, const std::vector<Transition>& all,
                           int64_t* most_held) {
    const std::string rows_held =
        absl::StrCat("SELECT count(*) FROM transitions WHERE session = ", session.id());
    for (int first = 0; first < kTotal; first += kBatch) {
      std::vector<Transition> batch(all.begin() + first, all.begin() + first + kBatch);
      absl::Notification durable;
      absl::Status committed;
      ASSERT_TRUE(session
                      .Ingest("i:logger", first / kBatch + 1, std::move(batch),
                              [&](absl::Status s, uint64_t) {
                                committed = s;
                                durable.Notify();
                              })
                      .ok());
      durable.WaitForNotification();
      ASSERT_TRUE(committed.ok()) << committed;
      if ((first + kBatch) % kInterval == 0) {
        *most_held = std::max(*most_held, ::dynamem::testing::QueryInt(db(), rows_held));
        ASSERT_TRUE(manager_->CheckpointAll().ok());
        // The memory's window: its 1000 transitions and the repeats among them.
        EXPECT_LE(::dynamem::testing::QueryInt(db(), rows_held), kCapacity * 3 / 2)
            << "after " << first + kBatch;
      }
    }
  }

  // The rows of session `id` on disk.
  int64_t RowsHeld(int64_t id) {
    return ::dynamem::testing::QueryInt(
        db(), absl::StrCat("SELECT count(*) FROM transitions WHERE session = ", id));
  }

  // `s` holds the brute-force memory `fifo`, sample by sample, with its `repeats`, and has
  // logged every transition.
  static void ExpectMemory(Session& s, const std::deque<Transition>& fifo, int64_t repeats,
                           absl::string_view what) {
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
  }

  // An export of session `name` holds the `held` rows on disk, the last of `all`, numbered
  // from 0.
  void ExpectTheExportToHoldTheRowsOnDisk(const std::string& name,
                                          const std::vector<Transition>& all, int64_t held) {
    absl::StatusOr<std::unique_ptr<SessionManager::ExportCursor>> cursor =
        manager_->BeginExport(Ref(name));
    ASSERT_TRUE(cursor.ok()) << cursor.status();
    EXPECT_EQ((*cursor)->header().logged_transitions, static_cast<uint64_t>(held));
    size_t exported = 0;
    for (;;) {
      absl::StatusOr<std::vector<Transition>> batch = (*cursor)->Next();
      ASSERT_TRUE(batch.ok()) << batch.status();
      if (batch->empty()) break;
      for (const Transition& t : *batch) {
        EXPECT_TRUE(SameSample(t, all[kTotal - held + exported])) << "exported row " << exported;
        ++exported;
      }
    }
    EXPECT_EQ(exported, static_cast<size_t>(held));
  }

  std::string db() const { return dir_ + "/dynamem.db"; }
};

// 20,000 transitions into a memory of capacity 1000, checkpointed every 2,000: the disk keeps
// the live window (and what one interval adds), and a restart, a snapshot's restore and the
// brute-force FIFO (exact repeats not stored again) all hold the same memory. A tenth of the
// transitions repeat one learned 500 back (in the memory), 990 back (in it when repeated, gone
// from the memory and the disk soon after) or 1500 back (gone: stored again).
TEST_F(CompactionTest, ACompactedLogKeepsTheLiveWindowAndRestartsToTheSameMemory) {
  v1::CreateSessionRequest create;
  create.set_name("capped");
  *create.mutable_options() = PendulumSession(v1::ALGORITHM_DYNA);
  create.mutable_options()->mutable_model()->set_capacity(kCapacity);
  absl::StatusOr<std::shared_ptr<Session>> created = manager_->Create(FromProto(create));
  ASSERT_TRUE(created.ok()) << created.status();
  std::shared_ptr<Session> session = *created;
  const std::vector<Transition> all = TransitionsWithRepeats();
  int64_t repeats = 0;
  const std::deque<Transition> fifo = BruteForceMemory(all, &repeats);
  ASSERT_GT(repeats, 1000);

  int64_t most_held = 0;
  ASSERT_NO_FATAL_FAILURE(IngestCheckpointing(*session, all, &most_held));
  // Before a checkpoint, what one interval added besides.
  EXPECT_LE(most_held, kCapacity * 3 / 2 + kInterval);
  const int64_t held = RowsHeld(session->id());
  EXPECT_GE(held, kCapacity);
  ExpectMemory(*session, fifo, repeats, "live");
  ASSERT_TRUE(manager_->CreateSnapshot({Ref("capped"), "window", ""}).ok());

  session.reset();
  Close();
  Open();
  absl::StatusOr<std::shared_ptr<Session>> reloaded = manager_->Find(Ref("capped"));
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  ExpectMemory(**reloaded, fifo, repeats, "restarted");
  absl::StatusOr<std::vector<Finding>> findings = store_->Check();
  ASSERT_TRUE(findings.ok()) << findings.status();
  EXPECT_TRUE(findings->empty()) << ToString(findings->front());

  SnapshotRestore restore;
  restore.snapshot = "window";
  restore.target = SnapshotRestore::Target::kNewSession;
  restore.new_session = "restored";
  absl::StatusOr<std::shared_ptr<Session>> restored = manager_->RestoreSnapshot(restore);
  ASSERT_TRUE(restored.ok()) << restored.status();
  ExpectMemory(**restored, fifo, repeats, "restored");
  EXPECT_EQ(RowsHeld((*restored)->id()), held);
  ExpectTheExportToHoldTheRowsOnDisk("capped", all, held);
}

}  // namespace
}  // namespace dynamem::server
