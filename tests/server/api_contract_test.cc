// The v1 contract through the real daemon and its real API: every error carries its
// machine-readable details (reason, refused field, retry delay), every default fits any robot
// (no session is refused for its dimension when its options are left unset), and the option
// traps of the proto are closed.
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "tests/testing/daemon_test.h"

namespace dynamem {
namespace {

v1::SessionRef Ref(const std::string& name) {
  v1::SessionRef r;
  r.set_name(name);
  return r;
}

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

// A gRPC status as the client library sees it: its details decoded.
absl::Status Decoded(const grpc::Status& status) {
  return DecodeDetails(static_cast<absl::StatusCode>(status.error_code()), status.error_message(),
                       status.error_details());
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
    return Decoded(stub_->CreateSession(&context, request, &session));
  }
};

TEST_F(ApiContractTest, EveryAlgorithmAcceptsARobotOfAnyDimensionWithDefaults) {
  const std::vector<v1::Algorithm> algorithms = {v1::ALGORITHM_NONE,
                                                 v1::ALGORITHM_SARSA,
                                                 v1::ALGORITHM_Q_LEARNING,
                                                 v1::ALGORITHM_DYNA,
                                                 v1::ALGORITHM_PRIORITIZED_SWEEPING,
                                                 v1::ALGORITHM_LOOK_AHEAD_DYNA};
  for (const int dims : {1, 3, 4}) {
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
  const absl::Status not_found = Decoded(stub_->GetSession(&get, missing, &session));
  EXPECT_EQ(not_found.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ReasonOf(not_found), reason::kSessionNotFound);

  grpc::ClientContext act;
  v1::ActRequest request;
  *request.mutable_session() = Ref("m");
  request.add_state(0.0);
  request.add_state(0.0);
  v1::ActResponse answer;
  EXPECT_EQ(ReasonOf(Decoded(stub_->Act(&act, request, &answer))), reason::kNoAgent);

  grpc::ClientContext restore;
  v1::RestoreSnapshotRequest from_nothing;
  from_nothing.set_snapshot("none");
  from_nothing.set_new_session("x");
  const absl::Status no_snapshot =
      Decoded(stub_->RestoreSnapshot(&restore, from_nothing, &session));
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

}  // namespace
}  // namespace dynamem
