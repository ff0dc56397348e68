// An import through the real dynamemd that is cut short: SIGKILLed while its rows are staged,
// the restarted daemon has no session of that name and no staged row; cancelled by its client,
// the running daemon drops what it staged.

#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "dynamem/v1/dynamem.grpc.pb.h"
#include "gtest/gtest.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/sqlite_query.h"

namespace dynamem {
namespace {

class ImportDaemonTest : public testing::DaemonTest {
 protected:
  ImportDaemonTest() : DaemonTest("import_daemon_test") {}

  // The rows staged in the daemon's database, read with SQLite beside it.
  int64_t Staged() {
    return testing::QueryInt(daemon_->db(), "SELECT count(*) FROM import_staging");
  }
  // Waits up to 20 s for at least `rows` staged rows; the count last seen.
  int64_t WaitStaged(int64_t rows) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    int64_t seen = Staged();
    while (seen < rows && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      seen = Staged();
    }
    return seen;
  }
  // Opens an import of session `name` announcing 100,000 transitions and sends 5 batches of
  // 1000 of them.
  std::unique_ptr<grpc::ClientWriter<v1::SessionChunk>> StartImport(grpc::ClientContext* context,
                                                                    v1::Session* response,
                                                                    const std::string& name) {
    std::unique_ptr<grpc::ClientWriter<v1::SessionChunk>> writer =
        stub_->ImportSession(context, response);
    v1::SessionChunk header;
    header.mutable_header()->set_format_version(1);
    header.mutable_header()->set_name(name);
    *header.mutable_header()->mutable_options() =
        testing::PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
    header.mutable_header()->set_logged_transitions(100000);
    EXPECT_TRUE(writer->Write(header));
    for (int batch = 0; batch < 5; ++batch) {
      v1::SessionChunk chunk;
      for (v1::Transition& t : testing::PendulumTransitions(1000, 3 + batch)) {
        *chunk.mutable_transitions()->add_transitions() = std::move(t);
      }
      EXPECT_TRUE(writer->Write(chunk));
    }
    return writer;
  }
  grpc::Status Get(const std::string& name) {
    grpc::ClientContext context;
    v1::GetSessionRequest request;
    request.mutable_session()->set_name(name);
    v1::Session session;
    return stub_->GetSession(&context, request, &session);
  }
};

TEST_F(ImportDaemonTest, AnImportKilledMidStreamLeavesNoSessionAndNoStagedRows) {
  {
    grpc::ClientContext context;
    v1::Session response;
    std::unique_ptr<grpc::ClientWriter<v1::SessionChunk>> writer =
        StartImport(&context, &response, "half");
    ASSERT_EQ(WaitStaged(5000), 5000) << "the daemon holds the rows instead of staging them";
    daemon_->Kill();
    context.TryCancel();
  }
  EXPECT_EQ(Staged(), 5000);  // what the crash left, until the next start
  Start();
  EXPECT_EQ(Staged(), 0);
  EXPECT_EQ(Get("half").error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext context;
  v1::ListSessionsResponse listed;
  ASSERT_TRUE(stub_->ListSessions(&context, v1::ListSessionsRequest(), &listed).ok());
  EXPECT_EQ(listed.sessions_size(), 0);
}

TEST_F(ImportDaemonTest, ACancelledImportDropsWhatItStaged) {
  grpc::ClientContext context;
  v1::Session response;
  std::unique_ptr<grpc::ClientWriter<v1::SessionChunk>> writer =
      StartImport(&context, &response, "cancelled");
  ASSERT_EQ(WaitStaged(5000), 5000);
  context.TryCancel();
  EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::CANCELLED);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (Staged() > 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(Staged(), 0);
  EXPECT_EQ(Get("cancelled").error_code(), grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace dynamem
