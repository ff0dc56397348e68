// SessionManager and Session over a real Store in a temporary folder, in process: what the
// service tests cannot time or provoke, such as a Control step answered but not yet learned when
// its session is replaced (the service's Learner makes it a moment later), or a full disk at a
// checkpoint.
#include "server/session/session_manager.h"

#include <cmath>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/admin.h"
#include "proto/convert/predictions.h"
#include "proto/convert/session_calls.h"
#include "proto/convert/transitions.h"
#include "server/session/session.h"
#include "server/store/store.h"
#include "tests/server/store_fault_vfs.h"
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
        SessionManager::Open(store_.get(), SessionManagerOptions());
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
      absl::StatusOr<std::vector<Prediction>> predictions = s.Predict(FromProto(predict.queries()));
      EXPECT_TRUE(predictions.ok());
      v1::PredictResponse response;
      for (const Prediction& p : predictions.value_or(std::vector<Prediction>())) {
        dynamem::ToProto(p, /*is_forward=*/true, s.state_names(), response.add_predictions());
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
  old->LearnPending();  // as the service's Learner would, after the answer was written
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

}  // namespace
}  // namespace dynamem::server
