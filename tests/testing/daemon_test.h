// DaemonTest: the base of the fixtures that test the service through its real API: each test
// gets its own dynamemd (tests/testing/dynamemd.h) on a free loopback port with a fresh
// database in its TestDir, and a stub on a channel to it. The folder is removed after a test
// that passed and kept to look at after one that failed. Not thread-safe: the stub may be used
// from several threads (gRPC stubs are), Start and Restart only from the test's own.
#ifndef DYNAMEM_TESTS_TESTING_DAEMON_TEST_H_
#define DYNAMEM_TESTS_TESTING_DAEMON_TEST_H_

#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "dynamem/v1/dynamem.grpc.pb.h"
#include "grpcpp/client_context.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/security/credentials.h"
#include "gtest/gtest.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/test_dir.h"

namespace dynamem::testing {

// The reference to session `name`, as requests carry it.
inline v1::SessionRef Ref(const std::string& name) {
  v1::SessionRef ref;
  ref.set_name(name);
  return ref;
}

class DaemonTest : public ::testing::Test {
 protected:
  // `prefix` names the test's folder (TestDir).
  explicit DaemonTest(std::string prefix) : prefix_(std::move(prefix)) {}

  void SetUp() override {
    dir_ = TestDir(prefix_);
    Start();
  }
  void TearDown() override {
    daemon_.reset();
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  // Starts dynamemd (with `flags` added to its command line) on the test's database and
  // connects the stub to it.
  void Start(std::vector<std::string> flags = {}) {
    absl::StatusOr<std::unique_ptr<Dynamemd>> daemon = Dynamemd::Start(dir_, 0, std::move(flags));
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    daemon_ = *std::move(daemon);
    channel_ = grpc::CreateChannel(daemon_->address(), grpc::InsecureChannelCredentials());
    stub_ = v1::Dynamem::NewStub(channel_);
  }
  // GetStats of session `name`, expected to succeed.
  v1::Stats Stats(const std::string& name) {
    grpc::ClientContext context;
    v1::GetStatsRequest request;
    *request.mutable_session() = Ref(name);
    v1::Stats stats;
    EXPECT_TRUE(stub_->GetStats(&context, request, &stats).ok());
    return stats;
  }
  // CreateSession of `name` with `options`: its status.
  grpc::Status Create(const std::string& name, const v1::SessionOptions& options) {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(name);
    *request.mutable_options() = options;
    v1::Session session;
    return stub_->CreateSession(&context, request, &session);
  }
  // Stops dynamemd with SIGTERM, expects a clean exit, and starts it again on the same database.
  void Restart() {
    ASSERT_EQ(daemon_->Stop(), 0) << daemon_->log();
    Start();
  }

  std::string dir_;
  std::unique_ptr<Dynamemd> daemon_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Dynamem::Stub> stub_;

 private:
  std::string prefix_;
};

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_DAEMON_TEST_H_
