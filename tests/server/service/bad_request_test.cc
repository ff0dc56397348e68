// Each RPC's error for a bad request, through the real dynamemd: the code and a message that
// names the field. One daemon serves the suite; none of the requests reaches its sessions, which
// every test checks as it ends.
#include <cmath>
#include <cstdint>
#include <string>

#include "absl/strings/str_cat.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gmock/gmock.h"
#include "grpcpp/client_context.h"
#include "gtest/gtest.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/shared_daemon_test.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using testing::PendulumSession;
using testing::PendulumStartRequest;
using testing::PendulumTransitions;
using testing::Ref;

void Expect(const grpc::Status& status, grpc::StatusCode code, const std::string& words) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(words));
}

// Sessions "p" (SARSA) and "m" (model only), which no test changes.
class BadRequestTest : public testing::SharedDaemonTest {
 protected:
  static void SetUpTestSuite() {
    StartSuite("bad_request_test");
    if (daemon_ == nullptr) return;
    Create("p", PendulumSession(v1::ALGORITHM_SARSA));
    Create("m", PendulumSession(v1::ALGORITHM_NONE));
  }
  static void TearDownTestSuite() { StopSuite(); }

  void SetUp() override { ASSERT_NE(daemon_, nullptr) << "dynamemd did not start"; }
  // Nothing of the test's requests reached the sessions, and the daemon is fine.
  void TearDown() override {
    const v1::Stats stats = Stats("p");
    EXPECT_EQ(stats.memory_samples(), 0u);
    EXPECT_EQ(stats.steps(), 0u);
  }

  static void Create(const std::string& name, const v1::SessionOptions& options) {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = options;
    v1::Session session;
    const grpc::Status status = stub_->CreateSession(&context, request, &session);
    EXPECT_TRUE(status.ok()) << status.error_message();
  }
  static void Delete(const std::string& name) {
    grpc::ClientContext context;
    v1::DeleteSessionRequest request;
    *request.mutable_session() = Ref(name);
    v1::DeleteSessionResponse response;
    ASSERT_TRUE(stub_->DeleteSession(&context, request, &response).ok());
  }
  static v1::Stats Stats(const std::string& name) {
    grpc::ClientContext context;
    v1::GetStatsRequest request;
    *request.mutable_session() = Ref(name);
    v1::Stats stats;
    EXPECT_TRUE(stub_->GetStats(&context, request, &stats).ok());
    return stats;
  }

  // CreateSnapshot of session "p" named `name` (none when empty).
  static grpc::Status SnapshotOfP(const std::string& name) {
    grpc::ClientContext context;
    v1::CreateSnapshotRequest request;
    *request.mutable_session() = Ref("p");
    if (!name.empty()) request.set_name(name);
    v1::Snapshot snapshot;
    return stub_->CreateSnapshot(&context, request, &snapshot);
  }
  // CreateSession of a Dyna session "new" changed by `mutate`: INVALID_ARGUMENT with `words`.
  template <typename Mutate>
  static void CreateWith(Mutate mutate, const std::string& words) {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name("new");
    *request.mutable_options() = PendulumSession(v1::ALGORITHM_DYNA);
    mutate(request);
    v1::Session s;
    Expect(stub_->CreateSession(&context, request, &s), grpc::StatusCode::INVALID_ARGUMENT, words);
  }
  // A Control stream whose first request (an episode start of "p", changed by `mutate`) ends it
  // with `code` and `words`, unanswered.
  template <typename Mutate>
  static void ControlError(Mutate mutate, grpc::StatusCode code, const std::string& words) {
    grpc::ClientContext context;
    auto stream = stub_->Control(&context);
    const double start[2] = {M_PI, 0.0};
    v1::ControlRequest request = PendulumStartRequest("p", "r", 1, start);
    mutate(request);
    stream->Write(request);
    v1::ControlResponse response;
    EXPECT_FALSE(stream->Read(&response));
    Expect(stream->Finish(), code, words);
  }
  // A batch of one transition for session `name`, as client "l".
  static v1::IngestRequest Batch(const std::string& name, uint64_t sequence) {
    v1::IngestRequest request;
    *request.mutable_session() = Ref(name);
    request.set_client_id("l");
    request.set_sequence(sequence);
    *request.add_transitions() = PendulumTransitions(1, 1)[0];
    return request;
  }
  // An Ingest stream of `request` alone, ended unanswered with INVALID_ARGUMENT and `words`.
  static void IngestError(const v1::IngestRequest& request, const std::string& words) {
    grpc::ClientContext context;
    auto stream = stub_->Ingest(&context);
    stream->Write(request);
    stream->WritesDone();
    v1::IngestResponse response;
    EXPECT_FALSE(stream->Read(&response));
    Expect(stream->Finish(), grpc::StatusCode::INVALID_ARGUMENT, words);
  }
};

TEST_F(BadRequestTest, CreateSessionOfATakenNameIsAlreadyExists) {
  grpc::ClientContext context;
  v1::CreateSessionRequest request;
  request.set_name("p");
  *request.mutable_options() = PendulumSession(v1::ALGORITHM_SARSA);
  v1::Session s;
  Expect(stub_->CreateSession(&context, request, &s), grpc::StatusCode::ALREADY_EXISTS, "'p'");
}

TEST_F(BadRequestTest, CreateSessionNamesTheBadNameStateOrActions) {
  CreateWith([](v1::CreateSessionRequest& r) { r.set_name(""); }, "name");
  CreateWith(
      [](v1::CreateSessionRequest& r) { r.mutable_options()->mutable_state(1)->set_upper(-100); },
      "options.state[1]");
  CreateWith([](v1::CreateSessionRequest& r) { r.mutable_options()->clear_actions(); },
             "options.actions");
  CreateWith(
      [](v1::CreateSessionRequest& r) { r.mutable_options()->mutable_actions(1)->add_values(1); },
      "options.actions[1].values");
}

TEST_F(BadRequestTest, CreateSessionNamesTheBadModelOption) {
  CreateWith([](v1::CreateSessionRequest& r) { r.mutable_options()->mutable_model()->set_k(2); },
             "options.model.k");
  CreateWith(
      [](v1::CreateSessionRequest& r) {
        r.mutable_options()->mutable_model()->add_interval_limit(1);
      },
      "options.model.interval_limit");
}

TEST_F(BadRequestTest, CreateSessionNamesTheBadAgentOptionAndItsRange) {
  CreateWith(
      [](v1::CreateSessionRequest& r) { r.mutable_options()->mutable_agent()->set_alpha(2); },
      "alpha");
  CreateWith(
      [](v1::CreateSessionRequest& r) {
        r.mutable_options()->mutable_agent()->mutable_exploration()->set_decay(0);
      },
      "options.agent.exploration.decay must be in (0, 1], got 0");
  CreateWith(
      [](v1::CreateSessionRequest& r) {
        r.mutable_options()->mutable_agent()->mutable_exploration()->set_initial(1.5);
      },
      "options.agent.exploration.initial must be in [0, 1], got 1.5");
  CreateWith(
      [](v1::CreateSessionRequest& r) {
        r.mutable_options()->mutable_agent()->mutable_exploration()->set_minimum(0.5);
      },
      "options.agent.exploration.minimum must be in [0, 0.1], got 0.5");
  CreateWith(
      [](v1::CreateSessionRequest& r) {
        r.mutable_options()->mutable_agent()->set_algorithm(v1::ALGORITHM_UNSPECIFIED);
      },
      "options.agent.algorithm");
}

TEST_F(BadRequestTest, CreateSessionNamesTheBadGoal) {
  CreateWith([](v1::CreateSessionRequest& r) { r.mutable_options()->mutable_goal()->add_lower(0); },
             "options.goal");
}

// The hashed weights of all actions together are held to 2^26: an allocation past it would throw
// in the handler, and the stored session could not be loaded again.
TEST_F(BadRequestTest, CreateSessionRefusesMoreTileCodingWeightsThanTheBudget) {
  // 2^28 hashed weights for each of 1024 actions: 2 TiB.
  CreateWith(
      [](v1::CreateSessionRequest& r) {
        v1::SessionOptions* o = r.mutable_options();
        o->clear_actions();
        for (int a = 0; a < 1024; ++a) o->add_actions()->add_values(a);
        o->mutable_agent()->mutable_tile_coding()->set_hash_size(1u << 28);
      },
      "options.agent.tile_coding.hash_size must be at most 2^26 / 1024 actions = 65536, got "
      "268435456");
  // 2^24 hashed weights for each of 5 actions: 640 MiB of weights, past the 2^26 (512 MiB) that
  // keeps a checkpoint, the PS queue beside them, under SQLite's 1e9 bytes a value.
  CreateWith(
      [](v1::CreateSessionRequest& r) {
        v1::SessionOptions* o = r.mutable_options();
        o->clear_actions();
        for (int a = 0; a < 5; ++a) o->add_actions()->add_values(a);
        o->mutable_agent()->mutable_tile_coding()->set_hash_size(1u << 24);
      },
      "options.agent.tile_coding.hash_size must be at most 2^26 / 5 actions");
}

TEST_F(BadRequestTest, GetSessionOfAnUnknownNameIsNotFound) {
  grpc::ClientContext context;
  v1::GetSessionRequest request;
  *request.mutable_session() = Ref("nope");
  v1::Session s;
  Expect(stub_->GetSession(&context, request, &s), grpc::StatusCode::NOT_FOUND, "'nope'");
}

TEST_F(BadRequestTest, GetSessionWithoutAReferenceNamesTheSession) {
  grpc::ClientContext context;
  v1::GetSessionRequest request;
  v1::Session s;
  Expect(stub_->GetSession(&context, request, &s), grpc::StatusCode::INVALID_ARGUMENT, "session");
}

// A name no session could have is refused as such, not looked up.
TEST_F(BadRequestTest, GetSessionOfANameTooLongForAnySessionIsInvalid) {
  grpc::ClientContext context;
  v1::GetSessionRequest request;
  *request.mutable_session() = Ref(std::string(20000, 'y'));
  v1::Session s;
  const grpc::Status status = stub_->GetSession(&context, request, &s);
  Expect(status, grpc::StatusCode::INVALID_ARGUMENT, "session.name must be 1 to 128 bytes");
}

// A message that echoes a huge value is cut, not turned into RESOURCE_EXHAUSTED by gRPC.
TEST_F(BadRequestTest, AMessageEchoingHugeMetadataIsCut) {
  grpc::ClientContext context;
  context.AddMetadata("dynamem-session", std::string(6000, 'y'));  // within 8 KiB of metadata
  v1::GetSessionRequest request;
  *request.mutable_session() = Ref("p");
  v1::Session s;
  const grpc::Status status = stub_->GetSession(&context, request, &s);
  Expect(status, grpc::StatusCode::INVALID_ARGUMENT, "its metadata dynamem-session names 'yyy");
  EXPECT_LT(status.error_message().size(), 1100u);
}

TEST_F(BadRequestTest, GetClientNeedsAClientIdAndAKnownSession) {
  {
    grpc::ClientContext context;
    v1::GetClientRequest request;
    *request.mutable_session() = Ref("p");
    v1::ClientState r;
    Expect(stub_->GetClient(&context, request, &r), grpc::StatusCode::INVALID_ARGUMENT,
           "client_id");
  }
  grpc::ClientContext context;
  v1::GetClientRequest request;
  *request.mutable_session() = Ref("nope");
  request.set_client_id("robot");
  v1::ClientState r;
  Expect(stub_->GetClient(&context, request, &r), grpc::StatusCode::NOT_FOUND, "'nope'");
}

TEST_F(BadRequestTest, DeleteSessionOfAnUnknownIdIsNotFound) {
  grpc::ClientContext context;
  v1::DeleteSessionRequest request;
  request.mutable_session()->set_id(999);
  v1::DeleteSessionResponse r;
  Expect(stub_->DeleteSession(&context, request, &r), grpc::StatusCode::NOT_FOUND, "999");
}

TEST_F(BadRequestTest, ActNamesAStateOfTheWrongSize) {
  grpc::ClientContext context;
  v1::ActRequest request;
  *request.mutable_session() = Ref("p");
  request.add_state(0);
  v1::ActResponse r;
  Expect(stub_->Act(&context, request, &r), grpc::StatusCode::INVALID_ARGUMENT, "state");
}

TEST_F(BadRequestTest, ActOnAModelOnlySessionIsAFailedPrecondition) {
  grpc::ClientContext context;
  v1::ActRequest request;
  *request.mutable_session() = Ref("m");
  request.add_state(0);
  request.add_state(0);
  v1::ActResponse r;
  Expect(stub_->Act(&context, request, &r), grpc::StatusCode::FAILED_PRECONDITION, "no agent");
}

TEST_F(BadRequestTest, PredictNamesTheBadStateOrActionOfItsQuery) {
  {
    grpc::ClientContext context;
    v1::PredictRequest request;
    *request.mutable_session() = Ref("p");
    v1::PredictQuery* q = request.add_queries();
    q->add_state(0);
    q->add_state(NAN);
    v1::PredictResponse r;
    Expect(stub_->Predict(&context, request, &r), grpc::StatusCode::INVALID_ARGUMENT,
           "queries[0].state[1]");
  }
  grpc::ClientContext context;
  v1::PredictRequest request;
  *request.mutable_session() = Ref("p");
  v1::PredictQuery* q = request.add_queries();
  q->add_state(0);
  q->add_state(0);
  q->set_action(3);
  v1::PredictResponse r;
  Expect(stub_->Predict(&context, request, &r), grpc::StatusCode::INVALID_ARGUMENT,
         "queries[0].action");
}

TEST_F(BadRequestTest, LeadInNamesATargetOfTheWrongSize) {
  grpc::ClientContext context;
  v1::LeadInRequest request;
  *request.mutable_session() = Ref("p");
  request.add_target(1);
  v1::LeadInResponse r;
  Expect(stub_->LeadIn(&context, request, &r), grpc::StatusCode::INVALID_ARGUMENT, "target");
}

TEST_F(BadRequestTest, GetStatsOfAnUnknownSessionIsNotFound) {
  grpc::ClientContext context;
  v1::GetStatsRequest request;
  *request.mutable_session() = Ref("zzz");
  v1::Stats r;
  Expect(stub_->GetStats(&context, request, &r), grpc::StatusCode::NOT_FOUND, "'zzz'");
}

TEST_F(BadRequestTest, CreateSnapshotNeedsANameNotTaken) {
  Expect(SnapshotOfP(""), grpc::StatusCode::INVALID_ARGUMENT, "name");
  const grpc::Status taken = SnapshotOfP("taken");
  ASSERT_TRUE(taken.ok()) << taken.error_message();
  Expect(SnapshotOfP("taken"), grpc::StatusCode::ALREADY_EXISTS, "name: snapshot \"taken\"");
}

TEST_F(BadRequestTest, RestoreAndDeleteOfAnUnknownSnapshotAreNotFound) {
  {
    grpc::ClientContext context;
    v1::RestoreSnapshotRequest request;
    request.set_snapshot("none");
    request.set_new_session("x");
    v1::Session r;
    Expect(stub_->RestoreSnapshot(&context, request, &r), grpc::StatusCode::NOT_FOUND, "none");
  }
  grpc::ClientContext context;
  v1::DeleteSnapshotRequest request;
  request.set_snapshot("none");
  v1::DeleteSnapshotResponse r;
  Expect(stub_->DeleteSnapshot(&context, request, &r), grpc::StatusCode::NOT_FOUND, "none");
}

TEST_F(BadRequestTest, ExportOfAnUnknownSessionIsNotFoundBeforeAnyChunk) {
  grpc::ClientContext context;
  v1::ExportSessionRequest request;
  *request.mutable_session() = Ref("nope");
  auto reader = stub_->ExportSession(&context, request);
  v1::SessionChunk chunk;
  EXPECT_FALSE(reader->Read(&chunk));
  Expect(reader->Finish(), grpc::StatusCode::NOT_FOUND, "'nope'");
}

TEST_F(BadRequestTest, ImportWithoutAHeaderIsRefused) {
  grpc::ClientContext context;
  v1::Session session;
  auto writer = stub_->ImportSession(&context, &session);
  v1::SessionChunk chunk;
  chunk.mutable_transitions();
  writer->Write(chunk);
  writer->WritesDone();
  Expect(writer->Finish(), grpc::StatusCode::INVALID_ARGUMENT, "header");
}

// More transitions than the header announces: refused while the stream still runs, not buffered
// to its end (a client streaming without end would exhaust the daemon's memory).
TEST_F(BadRequestTest, ImportOfMoreTransitionsThanItsHeaderAnnouncesIsRefused) {
  grpc::ClientContext context;
  v1::Session session;
  auto writer = stub_->ImportSession(&context, &session);
  v1::SessionChunk header;
  header.mutable_header()->set_format_version(1);
  header.mutable_header()->set_name("imported");
  *header.mutable_header()->mutable_options() = PendulumSession(v1::ALGORITHM_SARSA);
  header.mutable_header()->set_logged_transitions(3);
  ASSERT_TRUE(writer->Write(header));
  v1::SessionChunk chunk;
  for (const v1::Transition& t : PendulumTransitions(2, 1)) {
    *chunk.mutable_transitions()->add_transitions() = t;
  }
  for (int i = 0; i < 5; ++i) writer->Write(chunk);
  writer->WritesDone();
  Expect(writer->Finish(), grpc::StatusCode::INVALID_ARGUMENT,
         "header.logged_transitions is 3 but the stream holds more");
}

TEST_F(BadRequestTest, ControlNamesTheBadFieldOfItsFirstRequest) {
  ControlError([](v1::ControlRequest& r) { r.clear_session(); }, grpc::StatusCode::INVALID_ARGUMENT,
               "session");
  ControlError([](v1::ControlRequest& r) { r.clear_client_id(); },
               grpc::StatusCode::INVALID_ARGUMENT, "client_id");
  ControlError([](v1::ControlRequest& r) { r.set_state(1, INFINITY); },
               grpc::StatusCode::INVALID_ARGUMENT, "state[1]");
  ControlError([](v1::ControlRequest& r) { r.set_episode_start(false); },
               grpc::StatusCode::INVALID_ARGUMENT, "previous_state");
  ControlError([](v1::ControlRequest& r) { r.set_step(0); }, grpc::StatusCode::INVALID_ARGUMENT,
               "step");
}

TEST_F(BadRequestTest, ControlOfAModelOnlySessionIsAFailedPrecondition) {
  ControlError([](v1::ControlRequest& r) { *r.mutable_session() = Ref("m"); },
               grpc::StatusCode::FAILED_PRECONDITION, "no agent");
}

// Numbers are stored as signed 64-bit: a larger one would come back negative after a restart.
TEST_F(BadRequestTest, ControlStepsPastTheSigned64BitRangeAreRefused) {
  ControlError(
      [](v1::ControlRequest& r) { r.set_step(uint64_t{1} << 63); },
      grpc::StatusCode::INVALID_ARGUMENT,
      "step must be in [1, 2^63 - 1] (steps are numbered from 1), got 9223372036854775808");
}

TEST_F(BadRequestTest, IngestSequencesOutsideOneToTheSigned64BitRangeAreRefused) {
  for (const uint64_t sequence : {uint64_t{0}, uint64_t{1} << 63}) {
    IngestError(Batch("p", sequence),
                absl::StrCat("sequence must be in [1, 2^63 - 1] (batches are numbered from 1), "
                             "got ",
                             sequence));
  }
}

TEST_F(BadRequestTest, IngestNamesTheBadFieldOfATransition) {
  v1::IngestRequest request = Batch("p", 1);
  request.mutable_transitions(0)->add_next_state(1);
  IngestError(request, "transitions[0].next_state");
}

// A session deleted under an Ingest stream: its next batch is NOT_FOUND.
TEST_F(BadRequestTest, IngestIntoASessionDeletedUnderTheStreamIsNotFound) {
  Create("d", PendulumSession(v1::ALGORITHM_NONE));
  grpc::ClientContext context;
  auto stream = stub_->Ingest(&context);
  v1::IngestRequest request = Batch("d", 1);
  v1::IngestResponse response;
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  Delete("d");
  request.set_sequence(2);
  stream->Write(request);
  stream->WritesDone();
  EXPECT_FALSE(stream->Read(&response));
  Expect(stream->Finish(), grpc::StatusCode::NOT_FOUND, "'d'");
}

}  // namespace
}  // namespace dynamem
