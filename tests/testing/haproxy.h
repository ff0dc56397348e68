// Runs the real HAProxy (/usr/sbin/haproxy) for end-to-end tests and benchmarks, in front of
// dynamemd replicas on 127.0.0.1, with the configuration deploy/haproxy/dynamem-haproxy.py
// writes into the test's folder. Master-worker mode: ReloadCommand's SIGUSR2 makes it read a
// new replica list. A Haproxy owns its process and stops it in its destructor. Not thread-safe.
#ifndef DYNAMEM_TESTS_TESTING_HAPROXY_H_
#define DYNAMEM_TESTS_TESTING_HAPROXY_H_

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

extern char** environ;

namespace dynamem::testing {

inline constexpr char kHaproxy[] = "/usr/sbin/haproxy";

class Haproxy {
 public:
  // Listens on 127.0.0.1:`port`, its files in `dir`; `source_dir` is the repository's root.
  // After a reload the old process lives on for `hard_stop_after_s` at most.
  Haproxy(std::string dir, int port, std::string source_dir, int hard_stop_after_s = 30)
      : dir_(std::move(dir)),
        port_(port),
        source_dir_(std::move(source_dir)),
        hard_stop_after_s_(hard_stop_after_s) {}
  ~Haproxy() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
    }
  }
  Haproxy(const Haproxy&) = delete;
  Haproxy& operator=(const Haproxy&) = delete;

  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }
  std::string config() const { return dir_ + "/haproxy.cfg"; }
  // The shell command that writes the configuration for `replicas` and checks it.
  std::string WriteCommand(const std::vector<std::string>& replicas) const {
    return absl::StrCat("/usr/bin/python3 ", source_dir_,
                        "/deploy/haproxy/dynamem-haproxy.py --listen ", address(), " --replicas ",
                        absl::StrJoin(replicas, ","), " --hard-stop-after ", hard_stop_after_s_,
                        " --out ", config(), " --check");
  }
  // The shell command that switches the running proxy to `replicas`.
  std::string ReloadCommand(const std::vector<std::string>& replicas) const {
    return absl::StrCat(WriteCommand(replicas), " && kill -USR2 ", pid_);
  }
  absl::Status Start(const std::vector<std::string>& replicas) {
    if (std::system(WriteCommand(replicas).c_str()) != 0) {
      return absl::InternalError(
          absl::StrCat("dynamem-haproxy.py failed: ", WriteCommand(replicas)));
    }
    const std::string log = dir_ + "/haproxy.log";
    std::vector<std::string> args = {kHaproxy, "-W", "-db", "-f", config()};
    std::vector<char*> argv;
    for (std::string& arg : args) argv.push_back(arg.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t files;
    posix_spawn_file_actions_init(&files);
    posix_spawn_file_actions_addopen(&files, STDOUT_FILENO, log.c_str(),
                                     O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&files, STDOUT_FILENO, STDERR_FILENO);
    const int error = posix_spawn(&pid_, kHaproxy, &files, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&files);
    if (error != 0) return absl::InternalError(absl::StrCat("cannot start ", kHaproxy));
    return absl::OkStatus();
  }

 private:
  std::string dir_;
  int port_;
  std::string source_dir_;
  int hard_stop_after_s_;
  pid_t pid_ = -1;
};

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_HAPROXY_H_
