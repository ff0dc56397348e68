// The service through its real API: the dynamemd binary on a free loopback port with a temporary
// database, driven with the generated stubs. Restart (clean and crash), snapshot and export
// round trips, several clients on one session (the error of every RPC: bad_request_test.cc).
#include <cfloat>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gmock/gmock.h"
#include "grpcpp/generic/generic_stub.h"
#include "gtest/gtest.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using testing::PendulumSession;
using testing::PendulumStartRequest;
using testing::PendulumStepRequest;
using testing::PendulumTransitions;
using testing::Ref;

class ServiceTest : public testing::DaemonTest {
 protected:
  ServiceTest() : DaemonTest("service_test") {}

  v1::Session Create(const std::string& name, const v1::SessionOptions& options) {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = options;
    v1::Session session;
    const grpc::Status status = stub_->CreateSession(&context, request, &session);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return session;
  }

  // Ingests `transitions` in batches of `batch` as client `client`, numbered from `first_seq`;
  // returns the acks.
  std::vector<v1::IngestResponse> Ingest(const std::string& name, const std::string& client,
                                         const std::vector<v1::Transition>& transitions, int batch,
                                         uint64_t first_seq = 1) {
    grpc::ClientContext context;
    auto stream = stub_->Ingest(&context);
    uint64_t seq = first_seq;
    for (size_t i = 0; i < transitions.size(); i += batch, ++seq) {
      v1::IngestRequest request;
      *request.mutable_session() = Ref(name);
      request.set_client_id(client);
      request.set_sequence(seq);
      for (size_t j = i; j < std::min(transitions.size(), i + batch); ++j) {
        *request.add_transitions() = transitions[j];
      }
      EXPECT_TRUE(stream->Write(request));
    }
    stream->WritesDone();
    std::vector<v1::IngestResponse> acks;
    for (v1::IngestResponse ack; stream->Read(&ack);) acks.push_back(ack);
    const grpc::Status status = stream->Finish();
    EXPECT_TRUE(status.ok()) << status.error_message();
    return acks;
  }

  v1::Snapshot Snapshot(const std::string& session, const std::string& name) {
    grpc::ClientContext context;
    v1::CreateSnapshotRequest request;
    *request.mutable_session() = Ref(session);
    request.set_name(name);
    v1::Snapshot snapshot;
    const grpc::Status status = stub_->CreateSnapshot(&context, request, &snapshot);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return snapshot;
  }

  // RestoreSnapshot of `snapshot` into a new session `session`, or replacing it.
  grpc::Status Restore(const std::string& snapshot, const std::string& session, bool replace) {
    grpc::ClientContext context;
    v1::RestoreSnapshotRequest request;
    request.set_snapshot(snapshot);
    if (replace) {
      *request.mutable_replace() = Ref(session);
    } else {
      request.set_new_session(session);
    }
    v1::Session restored;
    return stub_->RestoreSnapshot(&context, request, &restored);
  }

  // Imports `chunks` on one stream, expected to create session `name`.
  void ImportExpecting(const std::vector<v1::SessionChunk>& chunks, const std::string& name) {
    grpc::ClientContext context;
    v1::Session session;
    auto writer = stub_->ImportSession(&context, &session);
    for (const v1::SessionChunk& chunk : chunks) ASSERT_TRUE(writer->Write(chunk));
    writer->WritesDone();
    const grpc::Status status = writer->Finish();
    ASSERT_TRUE(status.ok()) << status.error_message();
    EXPECT_EQ(session.name(), name);
  }

  // The session's export stream, header first.
  std::vector<v1::SessionChunk> Export(const std::string& session) {
    grpc::ClientContext context;
    v1::ExportSessionRequest request;
    *request.mutable_session() = Ref(session);
    auto reader = stub_->ExportSession(&context, request);
    std::vector<v1::SessionChunk> chunks;
    for (v1::SessionChunk chunk; reader->Read(&chunk);) chunks.push_back(chunk);
    const grpc::Status status = reader->Finish();
    EXPECT_TRUE(status.ok()) << status.error_message();
    return chunks;
  }

  // Restarts dynamemd with `flags`, creates SARSA session "p" and answers three steps of an
  // episode of client "robot" on a Control stream of `context`, which it leaves open; `next`
  // gets the step to send after them. Null after a failure.
  std::unique_ptr<grpc::ClientReaderWriter<v1::ControlRequest, v1::ControlResponse>>
  RestartWithAnEpisodeOpen(std::vector<std::string> flags, grpc::ClientContext* context,
                           v1::ControlRequest* next) {
    if (daemon_->Stop() != 0) {
      ADD_FAILURE() << daemon_->log();
      return nullptr;
    }
    Start(std::move(flags));
    Create("p", PendulumSession(v1::ALGORITHM_SARSA));
    const PendulumDynamics dynamics = *PendulumDynamics::Create({});
    auto stream = stub_->Control(context);
    double state[2] = {M_PI, 0.0};
    *next = PendulumStartRequest("p", "robot", 1, state);
    v1::ControlResponse response;
    for (uint64_t step = 1; step <= 3; ++step) {
      if (!(stream->Write(*next) && stream->Read(&response))) {
        ADD_FAILURE() << "step " << step << " not answered";
        return nullptr;
      }
      *next = PendulumStepRequest(dynamics, step + 1, response.action(), state);
    }
    return stream;
  }

  // Predictions of a fixed grid of queries, as bytes (comparable exactly).
  std::string Predictions(const std::string& name) {
    grpc::ClientContext context;
    v1::PredictRequest request;
    *request.mutable_session() = Ref(name);
    for (int i = 0; i < 60; ++i) {
      v1::PredictQuery* q = request.add_queries();
      q->add_state(-3.1 + 0.105 * i);
      q->add_state(-9 + 0.3 * i);
      q->set_action(i % 3);
    }
    v1::PredictResponse response;
    const grpc::Status status = stub_->Predict(&context, request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    EXPECT_EQ(response.predictions_size(), 60);
    return response.SerializeAsString();
  }

  // Greedy actions and Q values over the same grid, as bytes.
  std::string Actions(const std::string& name) {
    std::string out;
    for (int i = 0; i < 30; ++i) {
      grpc::ClientContext context;
      v1::ActRequest request;
      *request.mutable_session() = Ref(name);
      request.add_state(-3 + 0.2 * i);
      request.add_state(5 - 0.33 * i);
      v1::ActResponse response;
      EXPECT_TRUE(stub_->Act(&context, request, &response).ok());
      out += response.SerializeAsString();
    }
    return out;
  }

  // Runs `episodes` pendulum episodes of `steps` steps through one Control stream; returns the
  // transitions it sent.
  int RunControl(const std::string& name, const std::string& client, int episodes, int steps) {
    const PendulumDynamics dynamics = *PendulumDynamics::Create({});
    grpc::ClientContext context;
    auto stream = stub_->Control(&context);
    uint64_t step = 0;
    int transitions = 0;
    for (int e = 0; e < episodes; ++e) {
      double state[2] = {M_PI, 0.0};
      v1::ControlRequest request = PendulumStartRequest(name, client, ++step, state);
      v1::ControlResponse response;
      EXPECT_TRUE(stream->Write(request) && stream->Read(&response));
      for (int k = 0; k < steps; ++k) {
        EXPECT_GE(response.action(), 0);
        request = PendulumStepRequest(dynamics, ++step, response.action(), state);
        request.set_truncated(k + 1 == steps);
        EXPECT_TRUE(stream->Write(request) && stream->Read(&response));
        EXPECT_EQ(response.step(), step);
        ++transitions;
      }
      EXPECT_EQ(response.action(), -1);  // the episode ended
    }
    stream->WritesDone();
    const grpc::Status status = stream->Finish();
    EXPECT_TRUE(status.ok()) << status.error_message();
    return transitions;
  }
};

TEST_F(ServiceTest, SessionsCreateGetListDelete) {
  const v1::Session created = Create("arm", PendulumSession(v1::ALGORITHM_SARSA));
  EXPECT_EQ(created.name(), "arm");
  EXPECT_GT(created.id(), 0u);
  Create("model-only", PendulumSession(v1::ALGORITHM_NONE));
  {
    grpc::ClientContext context;
    v1::ListSessionsResponse list;
    ASSERT_TRUE(stub_->ListSessions(&context, {}, &list).ok());
    ASSERT_EQ(list.sessions_size(), 2);
    EXPECT_EQ(list.sessions(0).name(), "arm");
    EXPECT_EQ(list.sessions(1).name(), "model-only");
  }
  {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    request.mutable_session()->set_id(created.id());
    v1::Session got;
    ASSERT_TRUE(stub_->GetSession(&context, request, &got).ok());
    EXPECT_EQ(got.SerializeAsString(), created.SerializeAsString());
  }
  {
    grpc::ClientContext context;
    v1::DeleteSessionRequest request;
    *request.mutable_session() = Ref("arm");
    v1::DeleteSessionResponse response;
    ASSERT_TRUE(stub_->DeleteSession(&context, request, &response).ok());
  }
  Restart();
  grpc::ClientContext context;
  v1::ListSessionsResponse list;
  ASSERT_TRUE(stub_->ListSessions(&context, {}, &list).ok());
  ASSERT_EQ(list.sessions_size(), 1);
  EXPECT_EQ(list.sessions(0).name(), "model-only");
}

TEST_F(ServiceTest, RestartKeepsSessionMemoryAgentAndPredictions) {
  Create("p", PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING));
  const std::vector<v1::Transition> transitions = PendulumTransitions(3000, 1);
  const std::vector<v1::IngestResponse> acks = Ingest("p", "logger", transitions, 100);
  ASSERT_EQ(acks.size(), 30u);
  EXPECT_EQ(acks.back().durable_sequence(), 30u);
  EXPECT_EQ(RunControl("p", "robot", 3, 50), 150);
  const std::string predictions = Predictions("p");
  const std::string actions = Actions("p");
  const v1::Stats before = Stats("p");
  EXPECT_EQ(before.memory_samples(), 3150u);

  Restart();
  const v1::Stats after = Stats("p");
  EXPECT_EQ(after.memory_samples(), 3150u);
  EXPECT_EQ(after.logged_transitions(), 3150u);
  EXPECT_EQ(after.model_updates(), before.model_updates());
  EXPECT_EQ(after.real_updates(), before.real_updates());
  EXPECT_EQ(Predictions("p"), predictions);
  EXPECT_EQ(Actions("p"), actions);
}

TEST_F(ServiceTest, CrashLosesNothingAcknowledged) {
  Create("p", PendulumSession(v1::ALGORITHM_DYNA));
  const std::vector<v1::Transition> transitions = PendulumTransitions(2000, 2);
  const std::vector<v1::IngestResponse> acks = Ingest("p", "logger", transitions, 50);
  ASSERT_EQ(acks.size(), 40u);
  daemon_->Kill();
  Start();
  EXPECT_EQ(Stats("p").memory_samples(), 2000u);
  // A batch resent after the crash is acknowledged without being stored again.
  const std::vector<v1::Transition> again(transitions.end() - 50, transitions.end());
  const std::vector<v1::IngestResponse> resent = Ingest("p", "logger", again, 50, /*first_seq=*/40);
  ASSERT_EQ(resent.size(), 1u);
  EXPECT_EQ(resent[0].stored(), 0u);
  EXPECT_EQ(Stats("p").memory_samples(), 2000u);
}

// A control loop learns without waiting for the disk; each answer says how far its steps are
// durable, and after a crash the client resends the rest, which are stored once.
TEST_F(ServiceTest, ControlStepsResentAfterACrashAreStoredOnce) {
  Create("p", PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING));
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  std::vector<v1::ControlRequest> sent;
  uint64_t durable = 0;
  {
    grpc::ClientContext context;
    auto stream = stub_->Control(&context);
    double state[2] = {M_PI, 0.0};
    v1::ControlRequest request = PendulumStartRequest("p", "robot", 1, state);
    v1::ControlResponse response;
    for (uint64_t step = 1; step <= 300; ++step) {
      sent.push_back(request);
      ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
      EXPECT_LE(response.durable_step(), step);
      EXPECT_GE(response.durable_step(), durable);  // never goes back
      durable = response.durable_step();
      // Slow the loop now and then so that group commits land within it.
      if (step % 50 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(40));
      request = PendulumStepRequest(dynamics, step + 1, response.action(), state);
    }
    EXPECT_GE(durable, 200u);  // the 40 ms pauses let commits through
    daemon_->Kill();           // the crash; the stream dies with it
    stream->Finish().IgnoreError();
  }
  Start();
  const uint64_t memory_after_crash = Stats("p").memory_samples();
  EXPECT_GE(memory_after_crash, durable - 1);  // step 1 started the episode: no transition
  // The client resends everything not known durable, and a few it knows are (harmless).
  grpc::ClientContext context;
  auto stream = stub_->Control(&context);
  for (uint64_t step = durable - 5; step <= sent.size(); ++step) {
    v1::ControlRequest request = sent[step - 1];
    *request.mutable_session() = Ref("p");
    request.set_client_id("robot");
    v1::ControlResponse response;
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
    EXPECT_EQ(response.step(), step);
  }
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(Stats("p").memory_samples(), 299u);
  Restart();
  EXPECT_EQ(Stats("p").memory_samples(), 299u);
  EXPECT_EQ(Stats("p").logged_transitions(), 299u);
}

// SIGTERM: an open stream ends UNAVAILABLE at its next message, and the daemon stops as soon as
// no call is open, though clients stay connected. The drain timeout is an hour, so a daemon that
// waited for the connection to close would outlast the test's timeout.
TEST_F(ServiceTest, SigtermEndsStreamsAtTheirNextMessageAndStopsOnceNoCallIsOpen) {
  grpc::ClientContext context;
  // Should the step below be answered, the stream would wait for the next one: bounded.
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  v1::ControlRequest request;
  auto stream = RestartWithAnEpisodeOpen({"--drain_timeout_s", "3600"}, &context, &request);
  ASSERT_NE(stream, nullptr);
  v1::ControlResponse response;
  const size_t log_before = daemon_->log().size();  // it holds the first daemon's lines too
  int exit_status = -2;
  std::thread stopper([&] { exit_status = daemon_->Stop(); });
  // The step after SIGTERM has arrived (the daemon's log says so) is not answered.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!absl::StrContains(daemon_->log().substr(log_before), "stopping signal=SIGTERM") &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  // Meanwhile (the stream is still open) a new call is refused before it takes effect, and so
  // is a new stream.
  {
    grpc::ClientContext create_context;
    v1::CreateSessionRequest create;
    create.set_name("late");
    *create.mutable_options() = PendulumSession(v1::ALGORITHM_SARSA);
    v1::Session created;
    const grpc::Status refused = stub_->CreateSession(&create_context, create, &created);
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAVAILABLE) << refused.error_message();
    EXPECT_THAT(refused.error_message(), HasSubstr("shutting down"));
    grpc::ClientContext late_context;
    auto late = stub_->Control(&late_context);
    v1::ControlResponse late_response;
    const double start[2] = {M_PI, 0.0};
    EXPECT_FALSE(late->Write(PendulumStartRequest("p", "late", 1, start)) &&
                 late->Read(&late_response));
    EXPECT_EQ(late->Finish().error_code(), grpc::StatusCode::UNAVAILABLE);
  }
  EXPECT_FALSE(stream->Write(request) && stream->Read(&response));
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("shutting down"));
  stopper.join();
  EXPECT_EQ(exit_status, 0) << daemon_->log();
  EXPECT_THAT(daemon_->log(), Not(HasSubstr("are cancelled")));
  // The answered steps were kept: two transitions after the episode's start.
  Start();
  EXPECT_EQ(Stats("p").memory_samples(), 2u);
  grpc::ClientContext get_context;
  v1::GetSessionRequest get;
  *get.mutable_session() = Ref("late");
  v1::Session late_session;
  EXPECT_EQ(stub_->GetSession(&get_context, get, &late_session).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

// A stream still open when the drain timeout has passed is cancelled, and what it sent is kept.
TEST_F(ServiceTest, SigtermCancelsTheStreamsStillOpenAfterTheDrainTimeout) {
  grpc::ClientContext context;
  v1::ControlRequest next;
  auto stream = RestartWithAnEpisodeOpen({"--drain_timeout_s", "1"}, &context, &next);
  ASSERT_NE(stream, nullptr);
  EXPECT_EQ(daemon_->Stop(), 0) << daemon_->log();  // the robot sends nothing more
  EXPECT_THAT(daemon_->log(), HasSubstr("drain_timed_out after=1s"));
  EXPECT_FALSE(stream->Finish().ok());
  Start();
  EXPECT_EQ(Stats("p").memory_samples(), 2u);
}

// A step is answered before it is learned (the learning runs while the robot acts), yet no call
// sees the session without a step that was answered, and an episode's answers count all of its
// learning.
TEST_F(ServiceTest, EveryCallSeesTheAnsweredStepsLearned) {
  Create("p", PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING));
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  grpc::ClientContext context;
  auto stream = stub_->Control(&context);
  double state[2] = {M_PI, 0.0};
  v1::ControlRequest request = PendulumStartRequest("p", "robot", 1, state);
  v1::ControlResponse response;
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  uint64_t answered_updates = response.model_updates();
  constexpr int kSteps = 30;
  for (int k = 1; k <= kSteps; ++k) {
    request = PendulumStepRequest(dynamics, k + 1, response.action(), state);
    request.set_truncated(k == kSteps);
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
    answered_updates += response.model_updates();
    // Asked at once, before the next observation: the step is in the model and the counters.
    const v1::Stats stats = Stats("p");
    EXPECT_EQ(stats.steps(), static_cast<uint64_t>(k));
    EXPECT_EQ(stats.real_updates(), static_cast<uint64_t>(k));
    EXPECT_EQ(stats.memory_samples(), static_cast<uint64_t>(k));
  }
  EXPECT_EQ(response.action(), -1);
  EXPECT_EQ(answered_updates, Stats("p").model_updates());
  EXPECT_GT(answered_updates, 0u);
  stream->WritesDone();
  const grpc::Status status = stream->Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();
}

TEST_F(ServiceTest, SnapshotRestoreAndExportImportRoundTrips) {
  Create("p", PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING));
  Ingest("p", "logger", PendulumTransitions(1500, 3), 100);
  RunControl("p", "robot", 2, 40);
  const std::string predictions = Predictions("p");
  const std::string actions = Actions("p");
  {
    const v1::Snapshot snapshot = Snapshot("p", "first");
    EXPECT_EQ(snapshot.logged_transitions(), 1580u);
    EXPECT_EQ(snapshot.session_name(), "p");
  }
  // Learning goes on after the snapshot...
  Ingest("p", "logger", PendulumTransitions(500, 4), 100, /*first_seq=*/100);
  RunControl("p", "robot2", 2, 40);
  EXPECT_NE(Predictions("p"), predictions);
  // ...into a new session, the snapshot's state.
  ASSERT_TRUE(Restore("first", "p-copy", /*replace=*/false).ok());
  EXPECT_EQ(Predictions("p-copy"), predictions);
  EXPECT_EQ(Actions("p-copy"), actions);
  {  // A restore from an unknown snapshot leaves the session as it was.
    const std::string now = Predictions("p");
    const grpc::Status status = Restore("nope", "p", /*replace=*/true);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_THAT(status.error_message(), HasSubstr("nope"));
    EXPECT_EQ(Predictions("p"), now);
  }
  // Replacing the session puts it back.
  ASSERT_TRUE(Restore("first", "p", /*replace=*/true).ok());
  EXPECT_EQ(Predictions("p"), predictions);
  EXPECT_EQ(Actions("p"), actions);
  // Export and import.
  std::vector<v1::SessionChunk> chunks = Export("p");
  ASSERT_GE(chunks.size(), 2u);
  ASSERT_TRUE(chunks[0].has_header());
  EXPECT_EQ(chunks[0].header().logged_transitions(), 1580u);
  chunks[0].mutable_header()->set_name("p-imported");
  chunks[0].clear_checksum();  // the header was edited
  ASSERT_NO_FATAL_FAILURE(ImportExpecting(chunks, "p-imported"));
  EXPECT_EQ(Predictions("p-imported"), predictions);
  EXPECT_EQ(Actions("p-imported"), actions);
  // All of it survives a restart.
  Restart();
  EXPECT_EQ(Predictions("p-copy"), predictions);
  EXPECT_EQ(Predictions("p-imported"), predictions);
  EXPECT_EQ(Actions("p-imported"), actions);
  {
    grpc::ClientContext context;
    v1::ListSnapshotsResponse list;
    ASSERT_TRUE(stub_->ListSnapshots(&context, {}, &list).ok());
    ASSERT_EQ(list.snapshots_size(), 1);
    EXPECT_EQ(list.snapshots(0).name(), "first");
  }
  grpc::ClientContext context;
  v1::DeleteSnapshotRequest request;
  request.set_snapshot("first");
  v1::DeleteSnapshotResponse response;
  ASSERT_TRUE(stub_->DeleteSnapshot(&context, request, &response).ok());
}

// A snapshot or an export copies the agent, and the session's own checkpoint is still due: a
// restart after either keeps what the agent learned (both once marked it checkpointed).
TEST_F(ServiceTest, SnapshotAndExportLeaveTheCheckpointDue) {
  Create("snap", PendulumSession(v1::ALGORITHM_SARSA));
  Create("export", PendulumSession(v1::ALGORITHM_SARSA));
  RunControl("snap", "robot", 2, 30);
  RunControl("export", "robot", 2, 30);
  const std::string snap_actions = Actions("snap");
  const std::string export_actions = Actions("export");
  Snapshot("snap", "s");
  ASSERT_FALSE(Export("export").empty());
  Restart();
  EXPECT_EQ(Stats("snap").real_updates(), 60u);
  EXPECT_EQ(Stats("export").real_updates(), 60u);
  EXPECT_EQ(Actions("snap"), snap_actions);
  EXPECT_EQ(Actions("export"), export_actions);
}

// Huge finite rewards and states are valid numbers. The TD updates they caused overflowed
// weights to -inf, the checkpoint stored them, and the next start refused the session's agent
// state: dynamemd did not start at all. The agents now keep their learned state finite.
TEST_F(ServiceTest, HugeFiniteValuesLeaveTheDaemonRestartable) {
  v1::SessionOptions no_limits = PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
  no_limits.mutable_model()->clear_interval_limit();
  no_limits.mutable_model()->clear_reward_interval_limit();
  Create("sarsa", PendulumSession(v1::ALGORITHM_SARSA));
  Create("ps", no_limits);
  std::vector<v1::Transition> huge = PendulumTransitions(60, 11);
  for (size_t i = 0; i < huge.size(); i += 3) {
    huge[i].set_reward(-DBL_MAX);
    huge[i].set_state(1, 1e300);
  }
  Ingest("ps", "logger", huge, 20);
  Ingest("sarsa", "logger", huge, 20);
  grpc::ClientContext context;
  auto stream = stub_->Control(&context);
  double state[2] = {0.5, 0.0};
  v1::ControlRequest request = PendulumStartRequest("sarsa", "robot", 1, state);
  v1::ControlResponse response;
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  for (uint64_t step = 2; step <= 20; ++step) {
    request = PendulumStepRequest(*PendulumDynamics::Create({}), step, response.action(), state);
    request.set_reward(step % 2 ? -DBL_MAX : DBL_MAX);
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  }
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());
  RunControl("ps", "robot", 2, 20);
  const std::string actions = Actions("sarsa");
  Restart();
  EXPECT_EQ(Stats("sarsa").memory_samples(), 60u + 19);
  EXPECT_EQ(Stats("ps").memory_samples(), 60u + 40);
  EXPECT_EQ(Actions("sarsa"), actions);
}

// A client that cancels an import (instead of half-closing its stream) gets CANCELLED, and the
// session is not created: a failed read is not taken for the end of the stream.
TEST_F(ServiceTest, CancelledImportCreatesNothing) {
  Create("p", PendulumSession(v1::ALGORITHM_NONE));
  Ingest("p", "logger", PendulumTransitions(100, 3), 50);
  std::vector<v1::SessionChunk> chunks = Export("p");
  ASSERT_FALSE(chunks.empty());
  chunks[0].mutable_header()->set_name("imported");
  chunks[0].clear_checksum();  // the header was edited
  {
    grpc::ClientContext context;
    v1::Session session;
    auto writer = stub_->ImportSession(&context, &session);
    for (const v1::SessionChunk& chunk : chunks) ASSERT_TRUE(writer->Write(chunk));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // every chunk read
    context.TryCancel();
    EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  grpc::ClientContext context;
  v1::GetSessionRequest get;
  *get.mutable_session() = Ref("imported");
  v1::Session got;
  EXPECT_EQ(stub_->GetSession(&context, get, &got).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceTest, SeveralClientsOnOneSession) {
  Create("shared", PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING));
  const std::vector<v1::Transition> logged = PendulumTransitions(2000, 5);
  std::vector<std::thread> threads;
  int control_transitions[4] = {0, 0, 0, 0};
  for (int c = 0; c < 4; ++c) {
    threads.emplace_back([&, c] {
      control_transitions[c] = RunControl("shared", "robot" + std::to_string(c), 5, 40);
    });
  }
  uint64_t stored = 0;
  threads.emplace_back([&] {
    // 20 batches, then the last 5 sent again (a reconnect): stored once.
    for (const v1::IngestResponse& ack : Ingest("shared", "logger", logged, 100)) {
      stored += ack.stored();
    }
    const std::vector<v1::Transition> tail(logged.end() - 500, logged.end());
    for (const v1::IngestResponse& ack : Ingest("shared", "logger", tail, 100, 16)) {
      stored += ack.stored();
    }
  });
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(stored, 2000u);
  const v1::Stats stats = Stats("shared");
  EXPECT_EQ(stats.steps(), 4u * 5 * 40);
  EXPECT_EQ(stats.episodes(), 4u * 5);
  EXPECT_EQ(stats.ingested(), 2000u);
  // The robots start alike and may repeat one another's transitions exactly: those are learned
  // and logged, but stored in the memory once.
  EXPECT_EQ(stats.memory_samples() + stats.repeats(), 2000u + 800);
  EXPECT_EQ(stats.real_updates(), 2000u + 800);
  Restart();
  EXPECT_EQ(Stats("shared").memory_samples(), stats.memory_samples());
  EXPECT_EQ(Stats("shared").logged_transitions(), 2800u);
}

// An Ingest stream that fails while a batch is committing finishes from the store's commit
// callback, which must call Finish with the reactor's mutex released: gRPC may run OnDone (which
// deletes the reactor) on another thread at once, and dynamemd would abort with "Mutex unlocked
// when destroyed". A race, so many streams: a Finish under the lock fails it only now and then.
TEST_F(ServiceTest, IngestStreamsFailingWhileBatchesCommit) {
  Create("p", PendulumSession(v1::ALGORITHM_NONE));
  const std::vector<v1::Transition> transitions = PendulumTransitions(4, 9);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 300; ++i) {
        grpc::ClientContext context;
        auto stream = stub_->Ingest(&context);
        v1::IngestRequest request;
        *request.mutable_session() = Ref("p");
        request.set_client_id(absl::StrCat("l", t));
        request.set_sequence(i + 1);
        *request.add_transitions() = transitions[(i + t) % 4];
        stream->Write(request);
        request.set_sequence(0);  // the next batch is bad: the stream fails while the first commits
        stream->Write(request);
        stream->WritesDone();
        for (v1::IngestResponse ack; stream->Read(&ack);) {
        }
        const grpc::Status status = stream->Finish();
        EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
            << status.error_message();
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(Stats("p").ingested(), 4u * 300);
}

TEST_F(ServiceTest, HealthServiceAnswersServing) {
  grpc::GenericStub generic(channel_);
  grpc::ClientContext context;
  grpc::ByteBuffer request;  // HealthCheckRequest{service: ""} is the empty message
  grpc::Slice empty("");
  request = grpc::ByteBuffer(&empty, 1);
  grpc::ByteBuffer response;
  std::mutex mu;
  std::condition_variable done_cv;
  bool done = false;
  grpc::Status status;
  generic.UnaryCall(&context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request,
                    &response, [&](grpc::Status s) {
                      std::lock_guard<std::mutex> lock(mu);
                      status = s;
                      done = true;
                      done_cv.notify_one();
                    });
  std::unique_lock<std::mutex> lock(mu);
  done_cv.wait(lock, [&] { return done; });
  ASSERT_TRUE(status.ok()) << status.error_message();
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(response.Dump(&slices).ok());
  std::string bytes;
  for (const grpc::Slice& s : slices)
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  EXPECT_EQ(bytes, std::string("\x08\x01", 2));  // status: SERVING
}

// Server reflection (dynamemd --reflection) lists the service: a raw
// ServerReflectionRequest{list_services: ""} on the generic stub (the reflection client is not part
// of Debian's gRPC).
TEST_F(ServiceTest, ReflectionListsTheService) {
  daemon_.reset();
  Start({"--reflection"});
  grpc::GenericStub generic(channel_);
  grpc::ClientContext context;
  grpc::CompletionQueue cq;
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call = generic.PrepareCall(
      &context, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  const auto wait = [&cq](void* tag) {
    void* got = nullptr;
    bool ok = false;
    return cq.Next(&got, &ok) && got == tag && ok;
  };
  int tag = 0;
  call->StartCall(&tag);
  ASSERT_TRUE(wait(&tag));
  grpc::Slice request_bytes(std::string("\x3a\x00", 2));  // field 7 (list_services), empty
  grpc::ByteBuffer request(&request_bytes, 1);
  call->Write(request, &tag);
  ASSERT_TRUE(wait(&tag));
  grpc::ByteBuffer response;
  call->Read(&response, &tag);
  ASSERT_TRUE(wait(&tag));
  call->WritesDone(&tag);
  ASSERT_TRUE(wait(&tag));
  grpc::Status status;
  call->Finish(&status, &tag);
  void* got = nullptr;
  bool ok = false;
  ASSERT_TRUE(cq.Next(&got, &ok));
  EXPECT_TRUE(status.ok()) << status.error_message();
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(response.Dump(&slices).ok());
  std::string bytes;
  for (const grpc::Slice& s : slices)
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  EXPECT_THAT(bytes, HasSubstr("dynamem.v1.Dynamem"));
  EXPECT_THAT(bytes, HasSubstr("grpc.health.v1.Health"));
}

// An agent state larger than a message may be (this test's channel keeps gRPC's default 4 MiB
// receive limit) travels in parts of at most 1 MiB, both ways: the export's every message is
// under 4 MiB, the import of those chunks answers as the original does, and an import that ends
// before the state does creates nothing.
TEST_F(ServiceTest, AnAgentStateLargerThanAMessageTravelsInParts) {
  constexpr size_t kLimit = size_t{4} << 20;
  v1::SessionOptions options = PendulumSession(v1::ALGORITHM_SARSA);
  // 3 actions x 300000 hashed weights of 8 bytes: 7.2 MB of agent state.
  options.mutable_agent()->mutable_tile_coding()->set_hash_size(300000);
  Create("big", options);
  Ingest("big", "logger", PendulumTransitions(600, 3), 100);
  std::vector<v1::SessionChunk> chunks = Export("big");
  ASSERT_FALSE(chunks.empty());
  ASSERT_TRUE(chunks[0].has_header());
  const v1::SessionHeader& header = chunks[0].header();
  EXPECT_TRUE(header.agent_state().empty());
  EXPECT_GT(header.agent_state_size(), kLimit);
  EXPECT_EQ(header.logged_transitions(), 600u);
  uint64_t state_bytes = 0, transitions = 0;
  size_t parts = 0;
  for (const v1::SessionChunk& chunk : chunks) {
    EXPECT_LT(chunk.ByteSizeLong(), kLimit);
    if (chunk.has_agent_state_part()) {
      EXPECT_EQ(transitions, 0u) << "a part after the transitions";
      EXPECT_LE(chunk.agent_state_part().size(), size_t{1} << 20);
      state_bytes += chunk.agent_state_part().size();
      ++parts;
    }
    transitions += static_cast<uint64_t>(chunk.transitions().transitions_size());
  }
  EXPECT_EQ(state_bytes, header.agent_state_size());
  EXPECT_EQ(transitions, 600u);
  EXPECT_GE(parts, 7u);

  const auto import = [&](const std::vector<v1::SessionChunk>& stream) {
    grpc::ClientContext context;
    v1::Session session;
    auto writer = stub_->ImportSession(&context, &session);
    for (const v1::SessionChunk& chunk : stream) {
      if (!writer->Write(chunk)) break;
    }
    writer->WritesDone();
    return writer->Finish();
  };
  chunks[0].mutable_header()->set_name("big-copy");
  chunks[0].clear_checksum();  // the header was edited
  const grpc::Status imported = import(chunks);
  ASSERT_TRUE(imported.ok()) << imported.error_message();
  EXPECT_EQ(Actions("big-copy"), Actions("big"));
  EXPECT_EQ(Predictions("big-copy"), Predictions("big"));

  // The stream ends one part short of the state the header announced.
  std::vector<v1::SessionChunk> short_of_state(chunks.begin(), chunks.begin() + parts);
  short_of_state[0].mutable_header()->set_name("big-short");
  short_of_state[0].clear_checksum();
  const grpc::Status refused = import(short_of_state);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.error_message(), HasSubstr("header.agent_state_size"));
  grpc::ClientContext context;
  v1::GetSessionRequest get;
  *get.mutable_session() = Ref("big-short");
  v1::Session session;
  EXPECT_EQ(stub_->GetSession(&context, get, &session).error_code(), grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace dynamem
