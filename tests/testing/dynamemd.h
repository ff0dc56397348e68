// Runs the real dynamemd for end-to-end tests: the daemon built next to the test binary (the
// build tree's bin/dynamemd) on a free loopback port with a database in the test's folder,
// stopped with SIGTERM like a service manager would. A Dynamemd owns its process: the
// destructor kills a daemon that is still running. Not thread-safe; one per test.
#ifndef DYNAMEM_TESTS_TESTING_DYNAMEMD_H_
#define DYNAMEM_TESTS_TESTING_DYNAMEMD_H_

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "tests/testing/files.h"
#include "tests/testing/spawn.h"

namespace dynamem::testing {

// The folder of the running test binary.
inline std::string BinaryDir() {
  std::error_code error;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", error);
  return error ? std::string(".") : self.parent_path().string();
}

// A TCP port of 127.0.0.1 that was free a moment ago: bound as port 0, read back, closed (for
// tests that need a port nothing listens on).
inline int FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof(address);
  int port = -1;
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
    port = ntohs(address.sin_port);
  }
  close(fd);
  return port;
}

class Dynamemd {
 public:
  // Starts `dynamemd --address 127.0.0.1:PORT --db DIR/dynamem.db EXTRA...` with its output in
  // DIR/dynamemd.log and waits up to 30 s for its "serving on" line. port 0: the daemon binds a
  // free port itself and the line says which (no window in which another test could take it); a
  // given port restarts a daemon where the previous one listened.
  static absl::StatusOr<std::unique_ptr<Dynamemd>> Start(const std::string& dir, int port = 0,
                                                         std::vector<std::string> extra = {}) {
    std::unique_ptr<Dynamemd> daemon(new Dynamemd(dir, port));
    if (absl::Status s = daemon->Spawn(extra); !s.ok()) return s;
    return daemon;
  }

  ~Dynamemd() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }

  // "127.0.0.1:PORT".
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  std::string db() const { return dir_ + "/dynamem.db"; }
  std::string log() const { return Slurp(log_path()); }

  // SIGTERM, then waits for the exit: its exit status, or -1 when a signal ended it.
  int Stop() { return Signal(SIGTERM); }
  // SIGKILL: a crash of the daemon.
  void Kill() { Signal(SIGKILL); }
  // SIGHUP (re-read the token file), without waiting.
  void Hangup() {
    if (pid_ > 0) kill(pid_, SIGHUP);
  }
  // Whether the process is still running.
  bool Running() {
    if (pid_ > 0 && waitpid(pid_, nullptr, WNOHANG) == pid_) pid_ = -1;
    return pid_ > 0;
  }

 private:
  Dynamemd(std::string dir, int port) : dir_(std::move(dir)), port_(port) {}
  int Signal(int signal) {
    if (pid_ <= 0) return -1;
    kill(pid_, signal);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  std::string log_path() const { return dir_ + "/dynamemd.log"; }

  absl::Status Spawn(const std::vector<std::string>& extra) {
    const std::string binary = BinaryDir() + "/dynamemd";
    if (access(binary.c_str(), X_OK) != 0) {
      return absl::NotFoundError(absl::StrCat("no dynamemd next to the test binary: ", binary));
    }
    std::vector<std::string> args = {binary, "--address", address(), "--db", db()};
    args.insert(args.end(), extra.begin(), extra.end());
    const size_t log_start = log().size();
    absl::StatusOr<pid_t> pid =
        SpawnLogged(std::move(args), log_path(), /*append=*/true, /*new_group=*/false);
    if (!pid.ok()) return pid.status();
    pid_ = *pid;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return absl::UnavailableError(
            absl::StrCat("dynamemd on port ", port_, " exited at start: ", log()));
      }
      // The log is appended to across restarts: only this start's lines count.
      const std::string started = log().substr(log_start);
      const std::string kServing = "dynamemd: serving on 127.0.0.1:";
      if (const size_t at = started.find(kServing); at != std::string::npos) {
        port_ = std::atoi(started.c_str() + at + kServing.size());
        return absl::OkStatus();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return absl::DeadlineExceededError(
        absl::StrCat("dynamemd on port ", port_, " did not listen within 30 s: ", log()));
  }

  std::string dir_;
  int port_;
  pid_t pid_ = -1;
};

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_TESTING_DYNAMEMD_H_
