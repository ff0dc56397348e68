// DynamemService in process on a loopback port, over a real manager and store on a disk that
// can be slowed (FaultVfs). Built before its sessions are loaded, it refuses every kind of call
// (unary, Control, Ingest, export, import, backup) UNAVAILABLE with the reason LOADING until
// Serve hands it the manager, and the same server serves them from then on. The calls that wait
// on the disk run off gRPC's callback threads: a Control stream is answered while they wait.
#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "client/lib/grpc_status.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/convert/status_details.h"
#include "server/service/dynamem_service.h"
#include "tests/server/store/store_fault_vfs.h"
#include "tests/testing/manager_test.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem::server {
namespace {

void ExpectLoading(const grpc::Status& status, const std::string& call) {
  const absl::Status received = FromGrpcStatus(status);
  EXPECT_TRUE(absl::IsUnavailable(received)) << call << ": " << received;
  EXPECT_EQ(ReasonOf(received), reason::kLoading) << call << ": " << received;
  EXPECT_EQ(received.message(), "dynamemd is loading its sessions") << call;
}

class ServiceInProcessTest : public ::dynamem::testing::ManagerTest {
 protected:
  ServiceInProcessTest() : ManagerTest("service_in_process_test") {}

  void SetUp() override {
    testing::FaultVfs::Install().SlowDown(std::chrono::milliseconds(0));
    service_ = std::make_unique<DynamemService>(nullptr, 1);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_NE(port, 0);
    stub_ = v1::Dynamem::NewStub(
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    // As dynamemd's drain: gRPC may run a call's OnDone after the client has its answer, and
    // the reactor's last act is to leave the service's count of calls in flight.
    EXPECT_TRUE(service_->AwaitNoCalls(absl::Seconds(10)));
    server_->Shutdown(std::chrono::system_clock::now());
    server_->Wait();
    service_.reset();
    ManagerTest::TearDown();
  }

  grpc::Status CreatePendulum(const std::string& name = "p") {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = ::dynamem::testing::PendulumSession(v1::ALGORITHM_SARSA);
    v1::Session session;
    return stub_->CreateSession(&context, request, &session);
  }

  std::unique_ptr<DynamemService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::Dynamem::Stub> stub_;
};

TEST_F(ServiceInProcessTest, EveryKindOfCallIsRefusedUntilTheSessionsAreServed) {
  ExpectLoading(CreatePendulum(), "CreateSession");
  {
    grpc::ClientContext context;
    v1::ServerInfo info;
    ExpectLoading(stub_->GetServerInfo(&context, v1::GetServerInfoRequest(), &info),
                  "GetServerInfo");
  }
  {
    grpc::ClientContext context;
    auto control = stub_->Control(&context);
    control->WritesDone();
    ExpectLoading(control->Finish(), "Control");
  }
  {
    grpc::ClientContext context;
    auto ingest = stub_->Ingest(&context);
    ingest->WritesDone();
    ExpectLoading(ingest->Finish(), "Ingest");
  }
  {
    grpc::ClientContext context;
    v1::ExportSessionRequest request;
    request.mutable_session()->set_name("p");
    auto reader = stub_->ExportSession(&context, request);
    v1::SessionChunk chunk;
    EXPECT_FALSE(reader->Read(&chunk));
    ExpectLoading(reader->Finish(), "ExportSession");
  }
  {
    grpc::ClientContext context;
    v1::Session session;
    auto writer = stub_->ImportSession(&context, &session);
    writer->WritesDone();
    ExpectLoading(writer->Finish(), "ImportSession");
  }
  {
    grpc::ClientContext context;
    auto reader = stub_->BackupDatabase(&context, v1::BackupDatabaseRequest());
    v1::BackupDatabaseResponse response;
    EXPECT_FALSE(reader->Read(&response));
    ExpectLoading(reader->Finish(), "BackupDatabase");
  }

  Open();
  service_->Serve(manager_.get());
  EXPECT_TRUE(CreatePendulum().ok());
  grpc::ClientContext context;
  v1::GetSessionRequest request;
  request.mutable_session()->set_name("p");
  v1::Session session;
  ASSERT_TRUE(stub_->GetSession(&context, request, &session).ok());
  EXPECT_EQ(session.name(), "p");
}

TEST_F(ServiceInProcessTest, AControlStreamIsAnsweredWhileCreatesAndBackupsWaitOnASlowDisk) {
  Open();
  service_->Serve(manager_.get());
  ASSERT_TRUE(CreatePendulum().ok());
  grpc::ClientContext context;
  auto control = stub_->Control(&context);
  double state[2] = {3.0, 0.0};
  v1::ControlResponse response;
  ASSERT_TRUE(control->Write(::dynamem::testing::PendulumStartRequest("p", "robot", 1, state)) &&
              control->Read(&response));

  // Each write of the store now takes 100 ms: each create, and each backup's copy, waits on the
  // disk far longer than a step takes, more of them at once than gRPC has callback threads.
  testing::FaultVfs::Install().SlowDown(std::chrono::milliseconds(100));
  std::atomic<int> finished{0};
  std::vector<std::thread> creates;
  for (int i = 0; i < 4; ++i) {
    creates.emplace_back([&, i] {
      if (i % 2 == 0) {
        EXPECT_TRUE(CreatePendulum(absl::StrCat("slow-", i)).ok());
      } else {
        grpc::ClientContext backup;
        auto reader = stub_->BackupDatabase(&backup, v1::BackupDatabaseRequest());
        v1::BackupDatabaseResponse chunk;
        while (reader->Read(&chunk)) {
        }
        EXPECT_TRUE(reader->Finish().ok());
      }
      ++finished;
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the calls are in the handlers
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(control->Write(
                  ::dynamem::testing::PendulumStepRequest(dynamics, 2, response.action(), state)) &&
              control->Read(&response));
  const auto answered_in = std::chrono::duration_cast<std::chrono::milliseconds>(
      std::chrono::steady_clock::now() - start);
  EXPECT_EQ(finished.load(), 0) << "the step waited for a create or a backup";
  EXPECT_LT(answered_in.count(), 500);  // each takes several writes of 100 ms
  for (std::thread& t : creates) t.join();
  testing::FaultVfs::Install().SlowDown(std::chrono::milliseconds(0));
  control->WritesDone();
  EXPECT_TRUE(control->Finish().ok());
}

}  // namespace
}  // namespace dynamem::server
