// A session's capacity through the real daemon (dynamemd on a free loopback port, raw stubs):
// a create without one gets --default_capacity and GetSession shows it, its memory holds that
// many transitions and no more (the FIFO bound, against the count ingested), a capacity past
// --max_capacity and an unbounded memory on a daemon with a maximum are refused naming
// options.model.capacity, and an import chooses its capacity as a create does.
#include <algorithm>
#include <string>
#include <vector>

#include "client/lib/grpc_status.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using testing::PendulumSession;
using testing::PendulumTransitions;
using testing::Ref;

class CapacityTest : public testing::DaemonTest {
 protected:
  CapacityTest() : DaemonTest("capacity_test") {}

  v1::ModelOptions StoredModel(const std::string& name) {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    *request.mutable_session() = Ref(name);
    v1::Session session;
    EXPECT_TRUE(stub_->GetSession(&context, request, &session).ok());
    return session.options().model();
  }

  // `n` transitions in batches of 500 as client "logger".
  void Ingest(const std::string& name, int n) {
    grpc::ClientContext context;
    auto stream = stub_->Ingest(&context);
    const std::vector<v1::Transition> transitions = PendulumTransitions(n, 5);
    uint64_t sequence = 0;
    for (size_t first = 0; first < transitions.size(); first += 500) {
      v1::IngestRequest request;
      *request.mutable_session() = Ref(name);
      request.set_client_id("logger");
      request.set_sequence(++sequence);
      for (size_t i = first; i < std::min(transitions.size(), first + 500); ++i) {
        *request.add_transitions() = transitions[i];
      }
      ASSERT_TRUE(stream->Write(request));
    }
    stream->WritesDone();
    for (v1::IngestResponse response; stream->Read(&response);) {
    }
    const grpc::Status status = stream->Finish();
    ASSERT_TRUE(status.ok()) << status.error_message();
  }

  // The export of session `name` as its chunks.
  std::vector<v1::SessionChunk> Export(const std::string& name) {
    std::vector<v1::SessionChunk> chunks;
    grpc::ClientContext context;
    v1::ExportSessionRequest request;
    *request.mutable_session() = Ref(name);
    auto reader = stub_->ExportSession(&context, request);
    for (v1::SessionChunk chunk; reader->Read(&chunk);) chunks.push_back(chunk);
    EXPECT_TRUE(reader->Finish().ok());
    return chunks;
  }

  grpc::Status Import(const std::vector<v1::SessionChunk>& chunks) {
    grpc::ClientContext context;
    v1::Session session;
    auto writer = stub_->ImportSession(&context, &session);
    for (const v1::SessionChunk& chunk : chunks) writer->Write(chunk);
    writer->WritesDone();
    return writer->Finish();
  }

  static void ExpectCapacityRefused(const grpc::Status& status, const std::string& field) {
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr("--max_capacity"));
    EXPECT_EQ(FieldOf(FromGrpcStatus(status)), field);
  }
};

TEST_F(CapacityTest, ACreateWithoutOneGetsTheDaemonsDefault) {
  ASSERT_TRUE(Create("p", PendulumSession(v1::ALGORITHM_NONE)).ok());
  const v1::ModelOptions model = StoredModel("p");
  EXPECT_EQ(model.capacity(), 100000u);
  EXPECT_FALSE(model.unbounded_capacity());
}

TEST_F(CapacityTest, TheDefaultBoundsTheMemoryAndTheMaximumIsEnforced) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--default_capacity=5000", "--max_capacity=20000"});
  ASSERT_TRUE(Create("p", PendulumSession(v1::ALGORITHM_DYNA)).ok());
  EXPECT_EQ(StoredModel("p").capacity(), 5000u);
  Ingest("p", 6000);
  const v1::Stats stats = Stats("p");
  EXPECT_EQ(stats.memory_samples(), 5000u);  // the oldest 1000 replaced
  EXPECT_EQ(stats.logged_transitions(), 6000u);

  v1::SessionOptions options = PendulumSession(v1::ALGORITHM_NONE);
  options.mutable_model()->set_capacity(20001);
  ExpectCapacityRefused(Create("big", options), "options.model.capacity");
  options.mutable_model()->set_capacity(0);
  options.mutable_model()->set_unbounded_capacity(true);
  ExpectCapacityRefused(Create("big", options), "options.model.capacity");
  options.mutable_model()->set_capacity(20000);
  options.mutable_model()->set_unbounded_capacity(false);
  ASSERT_TRUE(Create("big", options).ok());
  EXPECT_EQ(StoredModel("big").capacity(), 20000u);
  // A capacity with unbounded_capacity is a contradiction on any daemon.
  options.mutable_model()->set_unbounded_capacity(true);
  const grpc::Status both = Create("both", options);
  EXPECT_EQ(both.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(FieldOf(FromGrpcStatus(both)), "options.model.capacity");
}

// An import's header chooses its defaults as a create does, but a log longer than the default
// capacity is not cut to it.
TEST_F(CapacityTest, AnImportWithoutACapacityGetsTheDefaultUnlessItsLogIsLonger) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--default_capacity=5000"});
  const auto import = [&](const std::string& name, int n) {
    std::vector<v1::SessionChunk> chunks(1);
    v1::SessionHeader* header = chunks[0].mutable_header();
    header->set_format_version(1);
    header->set_name(name);
    *header->mutable_options() = PendulumSession(v1::ALGORITHM_NONE);
    header->set_logged_transitions(n);
    const std::vector<v1::Transition> transitions = PendulumTransitions(n, 3);
    for (int first = 0; first < n; first += 3000) {
      v1::SessionChunk& chunk = chunks.emplace_back();
      for (int i = first; i < std::min(n, first + 3000); ++i) {
        *chunk.mutable_transitions()->add_transitions() = transitions[i];
      }
    }
    return Import(chunks);
  };
  ASSERT_TRUE(import("short", 4000).ok());
  EXPECT_EQ(StoredModel("short").capacity(), 5000u);
  const grpc::Status refused = import("long", 6000);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << refused.error_message();
  EXPECT_THAT(refused.error_message(), HasSubstr("--default_capacity"));
  EXPECT_EQ(FieldOf(FromGrpcStatus(refused)), "header.options.model.capacity");
}

TEST_F(CapacityTest, UnboundedOnlyWithoutAMaximumAndImportsAreHeldToIt) {
  ASSERT_EQ(daemon_->Stop(), 0);
  Start({"--max_capacity=0"});
  v1::SessionOptions options = PendulumSession(v1::ALGORITHM_NONE);
  options.mutable_model()->set_unbounded_capacity(true);
  ASSERT_TRUE(Create("free", options).ok());
  EXPECT_EQ(StoredModel("free").capacity(), 0u);
  EXPECT_TRUE(StoredModel("free").unbounded_capacity());
  std::vector<v1::SessionChunk> chunks = Export("free");
  ASSERT_FALSE(chunks.empty());
  chunks[0].mutable_header()->set_name("copy");
  chunks[0].clear_checksum();  // the header was edited

  ASSERT_EQ(daemon_->Stop(), 0);
  Start();  // the default maximum
  ExpectCapacityRefused(Import(chunks), "header.options.model.capacity");
  // The session made where it was allowed is served as it is.
  EXPECT_TRUE(StoredModel("free").unbounded_capacity());
}

TEST_F(CapacityTest, TheFlagsAreChecked) {
  ASSERT_EQ(daemon_->Stop(), 0);
  for (const std::vector<std::string>& flags : std::vector<std::vector<std::string>>{
           {"--default_capacity=100"}, {"--max_capacity=1000"}, {"--max_capacity=4294967296"}}) {
    EXPECT_FALSE(testing::Dynamemd::Start(dir_, 0, flags).ok()) << flags[0];
  }
}

}  // namespace
}  // namespace dynamem
