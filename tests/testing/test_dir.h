// A folder of the current test for tests that write files (a database, a process's output):
// CTest runs tests in parallel, and other runs of the suite (another build tree, the sanitizer
// pass) may be on the machine at the same time.
#ifndef DYNAMEM_TESTS_TESTING_TEST_DIR_H_
#define DYNAMEM_TESTS_TESTING_TEST_DIR_H_

#include <unistd.h>

#include <filesystem>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "gtest/gtest.h"

namespace dynamem::testing {

// `prefix`_TEST_PID under the test temp dir, created empty on first use in the process: a folder
// left by an earlier run whose process had the same pid (pids are reused) would otherwise hand
// this test its database.
inline std::string TestDir(absl::string_view prefix) {
  const ::testing::TestInfo* test = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::string dir =
      absl::StrCat(::testing::TempDir(), prefix, "_", test->name(), "_", getpid());
  static std::set<std::string>* const prepared = new std::set<std::string>;
  if (prepared->insert(dir).second) std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_TEST_DIR_H_
