// The fixture of the end-to-end tests of the client side: each test gets its own dynamemd
// (tests/testing/dynamemd.h) on a free loopback port with a fresh database, and runs the real
// `dynamem` binary against it; TearDown stops the daemon with SIGTERM and expects exit 0, so
// every test also checks that nothing it did brought the daemon down.
#ifndef DYNAMEM_TESTS_TESTING_REMOTE_TESTING_H_
#define DYNAMEM_TESTS_TESTING_REMOTE_TESTING_H_

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "client/cli/csv.h"
#include "gtest/gtest.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/run_dynamem.h"

namespace dynamem::testing {

class RemoteTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<Dynamemd>> daemon = Dynamemd::Start(Dir());
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    daemon_ = *std::move(daemon);
  }
  void TearDown() override {
    if (daemon_ != nullptr) {
      EXPECT_EQ(daemon_->Stop(), 0) << daemon_->log();
    }
    if (!HasFailure()) std::filesystem::remove_all(Dir());  // kept to look at when it failed
  }

  static std::string Dir() { return TestDir("client_remote_test"); }
  // `dynamem ARGS --server ADDRESS`.
  RunResult Remote(const std::string& args) const {
    return RunDynamem(Dir(), absl::StrCat(args, " --server ", daemon_->address()));
  }
  RunResult Dynamem(const std::string& args) const { return RunDynamem(Dir(), args); }
  // `dynamem train` of the pendulum; ASSERTs success.
  void Train(const std::string& session, const std::string& algo, int trials,
             const std::string& out) const {
    const RunResult run =
        Remote(absl::StrCat("train --env pendulum --algo ", algo, " --trials ", trials,
                            " --session ", session, " --no-plots --out ", out));
    ASSERT_EQ(run.exit_code, 0) << run.err << "\n" << daemon_->log();
  }

  std::unique_ptr<Dynamemd> daemon_;
};

// One error line on stderr, exit status 2, nothing on stdout.
inline void ExpectCliError(const RunResult& run, const std::string& message) {
  EXPECT_EQ(run.exit_code, 2) << run.err;
  EXPECT_EQ(run.err, message + "\n");
  EXPECT_EQ(run.out, "");
}

// The number after the first "key": in a JSON text that a number follows, if any. (Not
// <regex>: with -fsanitize GCC 12 warns inside libstdc++'s regex code.)
inline std::optional<double> JsonNumber(const std::string& json, const std::string& key) {
  const std::string needle = absl::StrCat("\"", key, "\":");
  for (size_t at = json.find(needle); at != std::string::npos; at = json.find(needle, at + 1)) {
    const size_t begin = at + needle.size();
    const size_t end = json.find_first_not_of("-+.0123456789eE", begin);
    double value;
    if (absl::SimpleAtod(json.substr(begin, end - begin), &value)) return value;
  }
  return std::nullopt;
}

inline CsvTable ReadTable(const std::string& path) {
  absl::StatusOr<CsvTable> table = ReadCsv(path);
  EXPECT_TRUE(table.ok()) << table.status();
  return table.ok() ? *std::move(table) : CsvTable();
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_REMOTE_TESTING_H_
