// SpawnLogged: starts a program for the tests that run real processes (dynamemd, haproxy,
// litestream), its standard output and error both in one log file. The caller owns the process
// it returns: it signals it (the whole group with kill(-pid, ...) when it has one of its own)
// and reaps it with waitpid. Thread-safe.
#ifndef DYNAMEM_TESTS_TESTING_SPAWN_H_
#define DYNAMEM_TESTS_TESTING_SPAWN_H_

#include <fcntl.h>
#include <spawn.h>
#include <sys/types.h>
#include <unistd.h>

#include <cstring>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

extern char** environ;

namespace dynamem::testing {

// Runs `args` (args[0] a path, or a name looked up in PATH) with the test's environment. `log`
// is appended to with `append`, truncated otherwise; with `new_group` the process leads a
// process group of its own (for a program that starts children, such as a launcher script).
// The pid, or INTERNAL naming the program when it cannot start.
inline absl::StatusOr<pid_t> SpawnLogged(std::vector<std::string> args, const std::string& log,
                                         bool append, bool new_group) {
  if (args.empty()) return absl::InvalidArgumentError("SpawnLogged: no program");
  std::vector<char*> argv;
  for (std::string& arg : args) argv.push_back(arg.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t files;
  posix_spawn_file_actions_init(&files);
  posix_spawn_file_actions_addopen(&files, STDOUT_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | (append ? O_APPEND : O_TRUNC), 0644);
  posix_spawn_file_actions_adddup2(&files, STDOUT_FILENO, STDERR_FILENO);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  if (new_group) {
    posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP);
    posix_spawnattr_setpgroup(&attributes, 0);
  }
  pid_t pid = -1;
  const int error = posix_spawnp(&pid, argv[0], &files, &attributes, argv.data(), environ);
  posix_spawn_file_actions_destroy(&files);
  posix_spawnattr_destroy(&attributes);
  if (error != 0) {
    return absl::InternalError(absl::StrCat("cannot start ", args[0], ": ", strerror(error)));
  }
  return pid;
}

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_SPAWN_H_
