// Quarantined sessions in ListSessions and `dynamem sessions`, through the real dynamemd: a
// session whose own row is damaged is listed in name order among the served ones, page by page,
// with its id and what was found instead of its options, until it is deleted.
#include <sqlite3.h>

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/run_dynamem.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class QuarantineListingTest : public testing::DaemonTest {
 protected:
  QuarantineListingTest() : DaemonTest("quarantine_listing_test") {}

  uint64_t Create(const std::string& name) {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = testing::PendulumSession(v1::ALGORITHM_DYNA);
    v1::Session session;
    const grpc::Status status = stub_->CreateSession(&context, request, &session);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return session.id();
  }
  // Every page of ListSessions, one session a page.
  std::vector<v1::Session> ListOneByOne() {
    std::vector<v1::Session> sessions;
    std::string token;
    do {
      grpc::ClientContext context;
      v1::ListSessionsRequest request;
      request.set_page_size(1);
      request.set_page_token(token);
      v1::ListSessionsResponse response;
      const grpc::Status status = stub_->ListSessions(&context, request, &response);
      EXPECT_TRUE(status.ok()) << status.error_message();
      if (!status.ok()) break;
      EXPECT_LE(response.sessions_size(), 1);
      for (const v1::Session& s : response.sessions()) sessions.push_back(s);
      token = response.next_page_token();
    } while (!token.empty());
    return sessions;
  }
};

TEST_F(QuarantineListingTest, AQuarantinedSessionIsListedWithItsFindingUntilDeleted) {
  Create("alpha");
  const uint64_t damaged = Create("damaged");
  Create("zeta");
  ASSERT_EQ(daemon_->Stop(), 0);
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(daemon_->db().c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE sessions SET options = x'00' WHERE name = 'damaged'", nullptr,
                         nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  Start();

  std::vector<v1::Session> listed = ListOneByOne();
  ASSERT_EQ(listed.size(), 3u);
  EXPECT_EQ(listed[0].name(), "alpha");
  EXPECT_FALSE(listed[0].has_quarantine());
  EXPECT_EQ(listed[0].options().actions_size(), 3);
  EXPECT_EQ(listed[1].name(), "damaged");
  EXPECT_EQ(listed[1].id(), damaged);
  ASSERT_TRUE(listed[1].has_quarantine());
  EXPECT_THAT(listed[1].quarantine().finding(), HasSubstr("sessions row"));
  EXPECT_FALSE(listed[1].has_options());
  EXPECT_EQ(listed[2].name(), "zeta");
  EXPECT_FALSE(listed[2].has_quarantine());
  // Listed, still not served.
  {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    request.mutable_session()->set_name("damaged");
    v1::Session session;
    EXPECT_EQ(stub_->GetSession(&context, request, &session).error_code(),
              grpc::StatusCode::DATA_LOSS);
  }

  const std::string server = "--server " + daemon_->address();
  testing::RunResult table = testing::RunDynamem(dir_, "sessions " + server);
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_THAT(table.out, HasSubstr(absl::StrCat("damaged", std::string(17, ' '))));
  EXPECT_THAT(table.out, HasSubstr(absl::StrCat(damaged, "  quarantined: ")));
  EXPECT_THAT(table.out, HasSubstr(listed[1].quarantine().finding()));
  EXPECT_THAT(table.out, HasSubstr("dyna"));
  testing::RunResult json = testing::RunDynamem(dir_, "sessions --json " + server);
  ASSERT_EQ(json.exit_code, 0) << json.err;
  EXPECT_THAT(json.out, HasSubstr("\"name\":\"damaged\""));
  EXPECT_THAT(json.out, HasSubstr("\"quarantined\":\""));

  {
    grpc::ClientContext context;
    v1::DeleteSessionRequest request;
    request.mutable_session()->set_name("damaged");
    v1::DeleteSessionResponse response;
    ASSERT_TRUE(stub_->DeleteSession(&context, request, &response).ok());
  }
  listed = ListOneByOne();
  ASSERT_EQ(listed.size(), 2u);
  EXPECT_EQ(listed[0].name(), "alpha");
  EXPECT_EQ(listed[1].name(), "zeta");
  table = testing::RunDynamem(dir_, "sessions " + server);
  EXPECT_THAT(table.out, Not(HasSubstr("quarantined")));
}

}  // namespace
}  // namespace dynamem
