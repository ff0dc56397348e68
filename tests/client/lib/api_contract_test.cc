// The v1 contract through the real daemon and its real API: every error carries its
// machine-readable details (reason, refused field, retry delay), every default fits any robot
// (no session is refused for its dimension when its options are left unset), and the option
// traps of the proto are closed.
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/client.h"
#include "client/lib/grpc_status.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "tests/testing/daemon_test.h"

namespace dynamem {
namespace {

using testing::Ref;

// `dims` state dimensions in [-1, 1] and two actions of one value each; everything else unset.
v1::SessionOptions Robot(int dims, v1::Algorithm algorithm) {
  v1::SessionOptions options;
  for (int d = 0; d < dims; ++d) {
    v1::StateDimension* dim = options.add_state();
    dim->set_lower(-1.0);
    dim->set_upper(1.0);
  }
  options.add_actions()->add_values(-1.0);
  options.add_actions()->add_values(1.0);
  options.mutable_agent()->set_algorithm(algorithm);
  return options;
}

class ApiContractTest : public testing::DaemonTest {
 protected:
  ApiContractTest() : DaemonTest("api_contract_test") {}

  absl::Status Create(const std::string& name, const v1::SessionOptions& options) {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = options;
    v1::Session session;
    return FromGrpcStatus(stub_->CreateSession(&context, request, &session));
  }
};

TEST_F(ApiContractTest, EveryAlgorithmAcceptsARobotOfAnyDimensionWithDefaults) {
  const std::vector<v1::Algorithm> algorithms = {v1::ALGORITHM_NONE,
                                                 v1::ALGORITHM_SARSA,
                                                 v1::ALGORITHM_Q_LEARNING,
                                                 v1::ALGORITHM_DYNA,
                                                 v1::ALGORITHM_PRIORITIZED_SWEEPING,
                                                 v1::ALGORITHM_LOOK_AHEAD_DYNA};
  for (const int dims : {1, 3, 4, 6}) {
    for (const v1::Algorithm algorithm : algorithms) {
      const std::string name = absl::StrCat("d", dims, "-", v1::Algorithm_Name(algorithm));
      EXPECT_TRUE(Create(name, Robot(dims, algorithm)).ok())
          << name << ": " << Create(name, Robot(dims, algorithm));
      // The stored options say what runs: no interval limit was filled in.
      grpc::ClientContext context;
      v1::GetSessionRequest request;
      *request.mutable_session() = Ref(name);
      v1::Session session;
      ASSERT_TRUE(stub_->GetSession(&context, request, &session).ok()) << name;
      EXPECT_EQ(session.options().model().interval_limit_size(), 0) << name;
    }
  }
}

TEST_F(ApiContractTest, InvalidArgumentNamesTheProtoFieldInItsDetails) {
  v1::SessionOptions options = Robot(2, v1::ALGORITHM_SARSA);
  options.mutable_agent()->set_alpha(2.0);
  const absl::Status alpha = Create("a", options);
  EXPECT_EQ(alpha.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FieldOf(alpha), "options.agent.alpha");
  EXPECT_EQ(ReasonOf(alpha), reason::kInvalidField);
  EXPECT_EQ(alpha.message(), "options.agent.alpha must be in (0, 1], got 2");

  options = Robot(2, v1::ALGORITHM_SARSA);
  options.mutable_state(1)->set_lower(5.0);
  EXPECT_EQ(FieldOf(Create("a", options)), "options.state[1]");

  options = Robot(2, v1::ALGORITHM_SARSA);
  options.mutable_agent()->set_gamma(-0.5);
  EXPECT_EQ(FieldOf(Create("a", options)), "options.agent.gamma");

  EXPECT_EQ(FieldOf(Create("", Robot(2, v1::ALGORITHM_SARSA))), "name");
}

TEST_F(ApiContractTest, RefusalsCarryAStableReason) {
  ASSERT_TRUE(Create("m", Robot(2, v1::ALGORITHM_NONE)).ok());
  EXPECT_EQ(ReasonOf(Create("m", Robot(2, v1::ALGORITHM_NONE))), reason::kSessionExists);

  grpc::ClientContext get;
  v1::GetSessionRequest missing;
  *missing.mutable_session() = Ref("nobody");
  v1::Session session;
  const absl::Status not_found = FromGrpcStatus(stub_->GetSession(&get, missing, &session));
  EXPECT_EQ(not_found.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ReasonOf(not_found), reason::kSessionNotFound);

  grpc::ClientContext act;
  v1::ActRequest request;
  *request.mutable_session() = Ref("m");
  request.add_state(0.0);
  request.add_state(0.0);
  v1::ActResponse answer;
  EXPECT_EQ(ReasonOf(FromGrpcStatus(stub_->Act(&act, request, &answer))), reason::kNoAgent);

  grpc::ClientContext restore;
  v1::RestoreSnapshotRequest from_nothing;
  from_nothing.set_snapshot("none");
  from_nothing.set_new_session("x");
  const absl::Status no_snapshot =
      FromGrpcStatus(stub_->RestoreSnapshot(&restore, from_nothing, &session));
  EXPECT_EQ(no_snapshot.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ReasonOf(no_snapshot), reason::kSnapshotNotFound);
  EXPECT_EQ(FieldOf(no_snapshot), std::nullopt);
}

TEST_F(ApiContractTest, OptionTrapsAreClosed) {
  // Exploration off with the initial rate alone: the minimum follows it down.
  v1::SessionOptions greedy = Robot(2, v1::ALGORITHM_SARSA);
  greedy.mutable_agent()->mutable_exploration()->set_initial(0.0);
  EXPECT_TRUE(Create("greedy", greedy).ok()) << Create("greedy", greedy);

  // A memory smaller than one fit could never answer.
  v1::SessionOptions tiny = Robot(2, v1::ALGORITHM_DYNA);
  tiny.mutable_model()->set_capacity(3);
  const absl::Status capacity = Create("tiny", tiny);
  EXPECT_EQ(FieldOf(capacity), "options.model.capacity") << capacity;

  // String fields are bounded.
  v1::SessionOptions named = Robot(2, v1::ALGORITHM_SARSA);
  named.mutable_state(0)->set_name(std::string(65, 'x'));
  EXPECT_EQ(FieldOf(Create("named", named)), "options.state[0].name");
  named.mutable_state(0)->set_name("theta dot");
  EXPECT_EQ(FieldOf(Create("named", named)), "options.state[0].name");
}

// Opens a Control stream on `context` for `client`, sends an episode start and returns its
// status: OK with the stream answering, or the refusal.
absl::Status StartEpisode(
    v1::Dynamem::Stub& stub, grpc::ClientContext* context, const std::string& session,
    const std::string& client, uint64_t step, bool take_over,
    std::unique_ptr<grpc::ClientReaderWriter<v1::ControlRequest, v1::ControlResponse>>* stream) {
  *stream = stub.Control(context);
  v1::ControlRequest request;
  *request.mutable_session() = Ref(session);
  request.set_client_id(client);
  request.set_take_over(take_over);
  request.set_step(step);
  request.add_state(0.1);
  request.add_state(-0.2);
  request.set_episode_start(true);
  v1::ControlResponse response;
  if ((*stream)->Write(request) && (*stream)->Read(&response)) return absl::OkStatus();
  return FromGrpcStatus((*stream)->Finish());
}

TEST_F(ApiContractTest, OneStreamDrivesAClientIdUnlessItIsTakenOver) {
  ASSERT_TRUE(Create("s", Robot(2, v1::ALGORITHM_SARSA)).ok());
  grpc::ClientContext first_context, second_context, third_context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::ControlRequest, v1::ControlResponse>> first, second,
      third;
  ASSERT_TRUE(StartEpisode(*stub_, &first_context, "s", "robot", 1, false, &first).ok());
  // A second robot with the same id is refused: its steps would pass for resends.
  const absl::Status refused =
      StartEpisode(*stub_, &second_context, "s", "robot", 1, false, &second);
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition) << refused;
  EXPECT_EQ(ReasonOf(refused), reason::kClientIdInUse);
  // A reconnecting robot takes its id over; the old stream ends at its next message.
  ASSERT_TRUE(StartEpisode(*stub_, &third_context, "s", "robot", 2, true, &third).ok());
  v1::ControlRequest step;
  step.set_step(3);
  step.add_state(0.0);
  step.add_state(0.0);
  step.set_episode_start(true);
  v1::ControlResponse response;
  EXPECT_TRUE(first->Write(step));
  EXPECT_FALSE(first->Read(&response));
  const absl::Status taken = FromGrpcStatus(first->Finish());
  EXPECT_EQ(taken.code(), absl::StatusCode::kAborted) << taken;
  EXPECT_EQ(ReasonOf(taken), reason::kClientTakenOver);
  // The stream that took over goes on.
  ASSERT_TRUE(third->Write(step));
  ASSERT_TRUE(third->Read(&response));
  EXPECT_EQ(response.step(), 3u);
  third->WritesDone();
  EXPECT_TRUE(third->Finish().ok());
  // Once its stream has ended, the id is free for a new stream.
  grpc::ClientContext fourth_context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::ControlRequest, v1::ControlResponse>> fourth;
  EXPECT_TRUE(StartEpisode(*stub_, &fourth_context, "s", "robot", 4, false, &fourth).ok());
}

TEST_F(ApiContractTest, MetadataThatNamesAnotherSessionIsRefused) {
  ASSERT_TRUE(Create("a", Robot(2, v1::ALGORITHM_NONE)).ok());
  ASSERT_TRUE(Create("b", Robot(2, v1::ALGORITHM_NONE)).ok());
  v1::GetStatsRequest request;
  *request.mutable_session() = Ref("a");
  v1::Stats stats;
  grpc::ClientContext agreeing;
  agreeing.AddMetadata("dynamem-session", "a");
  EXPECT_TRUE(stub_->GetStats(&agreeing, request, &stats).ok());
  grpc::ClientContext misrouted;
  misrouted.AddMetadata("dynamem-session", "b");
  const absl::Status status = FromGrpcStatus(stub_->GetStats(&misrouted, request, &stats));
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_EQ(ReasonOf(status), reason::kSessionMetadataMismatch);
  EXPECT_EQ(FieldOf(status), "session.name");  // the request's field, not the message's first word
}

TEST_F(ApiContractTest, AnImportWithoutChunksNamesTheHeader) {
  grpc::ClientContext context;
  v1::Session session;
  std::unique_ptr<grpc::ClientWriter<v1::SessionChunk>> writer =
      stub_->ImportSession(&context, &session);
  writer->WritesDone();
  const absl::Status status = FromGrpcStatus(writer->Finish());
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_EQ(FieldOf(status), "header");
}

TEST_F(ApiContractTest, ListsArePagedInNameOrder) {
  const std::vector<std::string> names = {"e", "a", "d", "b", "c"};
  for (const std::string& name : names)
    ASSERT_TRUE(Create(name, Robot(1, v1::ALGORITHM_NONE)).ok());
  std::vector<std::string> listed;
  int pages = 0;
  v1::ListSessionsRequest request;
  request.set_page_size(2);
  do {
    grpc::ClientContext context;
    v1::ListSessionsResponse response;
    ASSERT_TRUE(stub_->ListSessions(&context, request, &response).ok());
    EXPECT_LE(response.sessions_size(), 2);
    for (const v1::Session& s : response.sessions()) listed.push_back(s.name());
    request.set_page_token(response.next_page_token());
    ++pages;
  } while (!request.page_token().empty());
  EXPECT_EQ(listed, (std::vector<std::string>{"a", "b", "c", "d", "e"}));
  EXPECT_EQ(pages, 3);

  // Tokens the daemon did not give: not base64, a name without its tag ("b" in base64), a token
  // of the other list.
  std::string snapshots_token;
  {
    ASSERT_TRUE(Create("s", Robot(1, v1::ALGORITHM_NONE)).ok());
    for (const char* name : {"x", "y"}) {
      grpc::ClientContext context;
      v1::CreateSnapshotRequest create;
      *create.mutable_session() = Ref("s");
      create.set_name(name);
      v1::Snapshot snapshot;
      ASSERT_TRUE(stub_->CreateSnapshot(&context, create, &snapshot).ok());
    }
    grpc::ClientContext context;
    v1::ListSnapshotsRequest list;
    list.set_page_size(1);
    v1::ListSnapshotsResponse snapshots;
    ASSERT_TRUE(stub_->ListSnapshots(&context, list, &snapshots).ok());
    snapshots_token = snapshots.next_page_token();
    ASSERT_FALSE(snapshots_token.empty());
  }
  for (const std::string& token :
       {std::string("not a token"), std::string("Yg=="), std::string("AAAA"), snapshots_token}) {
    grpc::ClientContext context;
    request.set_page_token(token);
    v1::ListSessionsResponse response;
    const absl::Status refused = FromGrpcStatus(stub_->ListSessions(&context, request, &response));
    EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument) << token;
    EXPECT_EQ(FieldOf(refused), "page_token") << token;
  }

  // The client library reads every page.
  ClientOptions options;
  options.address = daemon_->address();
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  ASSERT_TRUE(client.ok());
  for (int i = 0; i < 120; ++i) {
    ASSERT_TRUE((*client)
                    ->CreateSession(absl::StrCat("many-", 100 + i), Robot(1, v1::ALGORITHM_NONE))
                    .ok());
  }
  absl::StatusOr<std::vector<v1::Session>> all = (*client)->ListSessions();
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 126u);
}

TEST_F(ApiContractTest, ARetryWithTheSameRequestIdGetsTheFirstAnswer) {
  const auto create = [&](const std::string& name, const std::string& request_id,
                          v1::Session* session) {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(name);
    request.set_request_id(request_id);
    *request.mutable_options() = Robot(2, v1::ALGORITHM_SARSA);
    return FromGrpcStatus(stub_->CreateSession(&context, request, session));
  };
  v1::Session first, retry, other;
  ASSERT_TRUE(create("x", "req-1", &first).ok());
  ASSERT_TRUE(create("x", "req-1", &retry).ok());
  EXPECT_EQ(retry.id(), first.id());
  const absl::Status reused = create("y", "req-1", &other);
  EXPECT_EQ(FieldOf(reused), "request_id") << reused;
  EXPECT_EQ(ReasonOf(reused), reason::kRequestIdReused);
  EXPECT_EQ(ReasonOf(create("x", "req-2", &other)), reason::kSessionExists);
  Restart();
  ASSERT_TRUE(create("x", "req-1", &retry).ok());
  EXPECT_EQ(retry.id(), first.id());

  const auto snapshot = [&](const std::string& request_id, v1::Snapshot* out,
                            const std::string& of = "x") {
    grpc::ClientContext context;
    v1::CreateSnapshotRequest request;
    *request.mutable_session() = Ref(of);
    request.set_name("snap");
    request.set_request_id(request_id);
    return FromGrpcStatus(stub_->CreateSnapshot(&context, request, out));
  };
  v1::Snapshot taken, again;
  ASSERT_TRUE(snapshot("snap-1", &taken).ok());
  ASSERT_TRUE(snapshot("snap-1", &again).ok());
  EXPECT_EQ(again.id(), taken.id());
  EXPECT_EQ(ReasonOf(snapshot("snap-2", &again)), reason::kSnapshotExists);
  // The same request of another session is no retry of this one: nothing was taken of it.
  ASSERT_TRUE(Create("other", Robot(2, v1::ALGORITHM_NONE)).ok());
  const absl::Status elsewhere = snapshot("snap-1", &again, "other");
  EXPECT_EQ(ReasonOf(elsewhere), reason::kRequestIdReused) << elsewhere;
  EXPECT_EQ(FieldOf(elsewhere), "request_id");

  // A restore over a session that goes on learning: its retry does not restore again.
  const auto restore = [&](const std::string& request_id, v1::Session* out) {
    grpc::ClientContext context;
    v1::RestoreSnapshotRequest request;
    request.set_snapshot("snap");
    *request.mutable_replace() = Ref("x");
    request.set_request_id(request_id);
    return FromGrpcStatus(stub_->RestoreSnapshot(&context, request, out));
  };
  v1::Session restored;
  ASSERT_TRUE(restore("restore-1", &restored).ok());
  grpc::ClientContext control_context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::ControlRequest, v1::ControlResponse>> stream;
  ASSERT_TRUE(StartEpisode(*stub_, &control_context, "x", "robot", 1, false, &stream).ok());
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());
  grpc::ClientContext numbering_context;
  v1::GetClientRequest numbering;
  *numbering.mutable_session() = Ref("x");
  numbering.set_client_id("robot");
  v1::ClientState state;
  ASSERT_TRUE(stub_->GetClient(&numbering_context, numbering, &state).ok());
  EXPECT_EQ(state.control_last_step(), 1u);
  ASSERT_TRUE(restore("restore-1", &restored).ok());
  grpc::ClientContext after_context;
  ASSERT_TRUE(stub_->GetClient(&after_context, numbering, &state).ok());
  EXPECT_EQ(state.control_last_step(), 1u) << "the retry restored the snapshot again";
}

// One episode of `steps` transitions through `loop`, on a made-up trajectory.
void RunEpisode(ControlLoop& loop, int steps) {
  std::vector<double> state = {0.3, -0.4};
  ASSERT_TRUE(loop.Start(state).ok());
  for (int t = 1; t < steps; ++t) {
    state = {0.3 + 0.01 * t, -0.4 + 0.02 * t};
    ASSERT_TRUE(loop.Step(-1.0, state).ok());
  }
  ASSERT_TRUE(loop.End(-1.0, {0.9, 0.9}, /*terminal=*/true).ok());
}

TEST_F(ApiContractTest, CountersAndTheCheckpointTimeSurviveARestart) {
  ClientOptions options;
  options.address = daemon_->address();
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  ASSERT_TRUE(client.ok()) << client.status();
  ASSERT_TRUE((*client)->CreateSession("c", Robot(2, v1::ALGORITHM_SARSA)).ok());
  {
    absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
        (*client)->OpenControl(SessionName("c"), {"robot"});
    ASSERT_TRUE(loop.ok()) << loop.status();
    RunEpisode(**loop, 10);
    RunEpisode(**loop, 5);
    ASSERT_TRUE((*loop)->Close().ok());
  }
  const absl::StatusOr<v1::Stats> before = (*client)->GetStats(SessionName("c"));
  ASSERT_TRUE(before.ok());
  EXPECT_EQ(before->steps(), 15u);
  EXPECT_EQ(before->episodes(), 2u);
  Restart();
  options.address = daemon_->address();
  client = Client::Connect(options);
  ASSERT_TRUE(client.ok()) << client.status();
  const absl::StatusOr<v1::Stats> after = (*client)->GetStats(SessionName("c"));
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->steps(), before->steps());
  EXPECT_EQ(after->episodes(), before->episodes());
  EXPECT_EQ(after->real_updates(), before->real_updates());
  EXPECT_GT(after->last_checkpoint_unix_micros(), 0);
}

TEST_F(ApiContractTest, ARestoreGivesBackTheSnapshotsNumberingSoAControlLoopResumes) {
  ClientOptions options;
  options.address = daemon_->address();
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  ASSERT_TRUE(client.ok()) << client.status();
  ASSERT_TRUE((*client)->CreateSession("r", Robot(2, v1::ALGORITHM_SARSA)).ok());
  const auto run = [&](int steps) {
    absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
        (*client)->OpenControl(SessionName("r"), {"robot"});
    ASSERT_TRUE(loop.ok()) << loop.status();
    RunEpisode(**loop, steps);
    ASSERT_TRUE((*loop)->Close().ok());
  };
  run(10);  // steps 1..11 (the start and 10 transitions)
  absl::StatusOr<v1::Snapshot> snapshot = (*client)->CreateSnapshot(SessionName("r"), "snap");
  ASSERT_TRUE(snapshot.ok()) << snapshot.status();
  EXPECT_EQ(snapshot->logged_transitions(), 10u);
  run(7);  // steps 12..19, lost to the restore
  ASSERT_TRUE((*client)->RestoreSnapshotInto("snap", SessionName("r")).ok());
  absl::StatusOr<v1::ClientState> numbering = (*client)->GetClient(SessionName("r"), "robot");
  ASSERT_TRUE(numbering.ok());
  EXPECT_EQ(numbering->control_durable_step(), 11u);
  EXPECT_EQ(numbering->control_last_step(), 11u);
  // The loop resumes after the snapshot's last step: every new step is learned once.
  run(6);
  absl::StatusOr<v1::Stats> stats = (*client)->GetStats(SessionName("r"));
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->logged_transitions(), 10u + 6u);
  numbering = (*client)->GetClient(SessionName("r"), "robot");
  EXPECT_EQ(numbering->control_durable_step(), 18u);

  // A new session from the snapshot, and an export's import, start from the same numbering.
  ASSERT_TRUE((*client)->RestoreSnapshot("snap", "copy").ok());
  EXPECT_EQ((*client)->GetClient(SessionName("copy"), "robot")->control_durable_step(), 11u);
  const std::string file = dir_ + "/r.dynamem";
  ASSERT_TRUE((*client)->Export(SessionName("r"), file).ok());
  ASSERT_TRUE((*client)->Import(file, "imported").ok());
  EXPECT_EQ((*client)->GetClient(SessionName("imported"), "robot")->control_durable_step(), 18u);
}

}  // namespace
}  // namespace dynamem
