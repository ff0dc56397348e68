// SharedDaemonTest: the base of the fixtures whose tests share one dynamemd (tests/testing/
// dynamemd.h) for the whole suite, for tests that do not interfere with each other (each uses
// its own sessions, or only reads the ones the suite set up). The suite's SetUpTestSuite calls
// StartSuite, its TearDownTestSuite StopSuite; the folder is removed after a suite that passed
// and kept to look at after one that failed. Not thread-safe: the stub may be used from several
// threads (gRPC stubs are), StartSuite and StopSuite only from the suite's own.
#ifndef DYNAMEM_TESTS_TESTING_SHARED_DAEMON_TEST_H_
#define DYNAMEM_TESTS_TESTING_SHARED_DAEMON_TEST_H_

#include <unistd.h>

#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/security/credentials.h"
#include "gtest/gtest.h"
#include "tests/testing/dynamemd.h"

namespace dynamem::testing {

class SharedDaemonTest : public ::testing::Test {
 protected:
  // Starts dynamemd (with `flags` added to its command line) on a fresh database in the folder
  // `prefix`_PID under the test temp dir, and connects the stub to it.
  static void StartSuite(const std::string& prefix, std::vector<std::string> flags = {}) {
    dir_ = absl::StrCat(::testing::TempDir(), prefix, "_", getpid());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    absl::StatusOr<std::unique_ptr<Dynamemd>> daemon = Dynamemd::Start(dir_, 0, std::move(flags));
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    daemon_ = *std::move(daemon);
    stub_ = v1::Dynamem::NewStub(
        grpc::CreateChannel(daemon_->address(), grpc::InsecureChannelCredentials()));
  }
  // Stops dynamemd with SIGTERM and expects a clean exit: no bad request of the suite broke it.
  static void StopSuite() {
    stub_.reset();
    if (daemon_ != nullptr) {
      EXPECT_EQ(daemon_->Stop(), 0) << daemon_->log();
    }
    daemon_.reset();
    const ::testing::TestSuite* suite = ::testing::UnitTest::GetInstance()->current_test_suite();
    if (suite != nullptr && !suite->Failed()) std::filesystem::remove_all(dir_);
  }

  static inline std::string dir_;
  static inline std::unique_ptr<Dynamemd> daemon_;
  static inline std::unique_ptr<v1::Dynamem::Stub> stub_;
};

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_SHARED_DAEMON_TEST_H_
