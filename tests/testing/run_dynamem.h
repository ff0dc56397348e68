// Helpers for end-to-end tests that run the real `dynamem` binary, whose path the test target
// compiles in as DYNAMEM_BINARY, in a folder of the test (test_dir.h).
#ifndef DYNAMEM_TESTS_TESTING_RUN_DYNAMEM_H_
#define DYNAMEM_TESTS_TESTING_RUN_DYNAMEM_H_

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <string>

#include "absl/strings/str_cat.h"
#include "tests/testing/files.h"
#include "tests/testing/test_dir.h"

#ifndef DYNAMEM_BINARY
#error "DYNAMEM_BINARY must name the dynamem binary (target_compile_definitions)"
#endif

namespace dynamem::testing {

struct RunResult {
  int exit_code;
  std::string out, err;
};

// Runs `dynamem ARGS` with stdout and stderr captured in files of `dir`.
inline RunResult RunDynamem(const std::string& dir, const std::string& args) {
  const std::string out = dir + "/stdout", err = dir + "/stderr";
  const int status =
      std::system(absl::StrCat(DYNAMEM_BINARY, " ", args, " >", out, " 2>", err).c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, Slurp(out), Slurp(err)};
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_RUN_DYNAMEM_H_
