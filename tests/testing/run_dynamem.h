// Helpers for end-to-end tests that run the real `dynamem` binary, whose path the test target
// compiles in as DYNAMEM_BINARY. Each test gets its own folder (CTest runs tests in parallel).
#ifndef DYNAMEM_TESTS_TESTING_RUN_DYNAMEM_H_
#define DYNAMEM_TESTS_TESTING_RUN_DYNAMEM_H_

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "gtest/gtest.h"
#include "tests/testing/files.h"

#ifndef DYNAMEM_BINARY
#error "DYNAMEM_BINARY must name the dynamem binary (target_compile_definitions)"
#endif

namespace dynamem::testing {

struct RunResult {
  int exit_code;
  std::string out, err;
};

// A folder of the current test and process under the test temp dir, created empty on first use
// in the process: a folder left by an earlier run whose process had the same pid (pids are
// reused) would otherwise hand this test its database.
inline std::string TestDir(absl::string_view prefix) {
  const ::testing::TestInfo* test = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::string dir =
      absl::StrCat(::testing::TempDir(), prefix, "_", test->name(), "_", getpid());
  static std::set<std::string>* const prepared = new std::set<std::string>;
  if (prepared->insert(dir).second) std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// Runs `dynamem ARGS` with stdout and stderr captured in files of `dir`.
inline RunResult RunDynamem(const std::string& dir, const std::string& args) {
  const std::string out = dir + "/stdout", err = dir + "/stderr";
  const int status =
      std::system(absl::StrCat(DYNAMEM_BINARY, " ", args, " >", out, " 2>", err).c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, Slurp(out), Slurp(err)};
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_RUN_DYNAMEM_H_
