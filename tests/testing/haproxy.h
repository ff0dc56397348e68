// Runs the real HAProxy (/usr/sbin/haproxy) for end-to-end tests and benchmarks, in front of
// dynamemd replicas on 127.0.0.1, with the configuration deploy/haproxy/dynamem-haproxy.py
// writes into the test's folder. Master-worker mode: ReloadCommand's SIGUSR2 makes it read a
// new replica list. A Haproxy owns its process and stops it in its destructor. Not thread-safe.
#ifndef DYNAMEM_TESTS_TESTING_HAPROXY_H_
#define DYNAMEM_TESTS_TESTING_HAPROXY_H_

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "tests/testing/spawn.h"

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
    absl::StatusOr<pid_t> pid = SpawnLogged({kHaproxy, "-W", "-db", "-f", config()}, log,
                                            /*append=*/true, /*new_group=*/false);
    if (!pid.ok()) return pid.status();
    pid_ = *pid;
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
