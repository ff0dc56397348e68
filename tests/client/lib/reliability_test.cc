// Backups, replication and a full disk against the real dynamemd, under the traffic of
// acked_traffic.h (robots and loggers that record what the daemon acknowledged as durable):
// - `dynamem backup` taken while the clients run, installed by `dynamemd --restore_backup` into
//   a new daemon, holds every transition acknowledged before the backup started;
// - `litestream replicate` beside the daemon, both killed with SIGKILL, `litestream restore`
//   into a new daemon: every acknowledged transition is there (skipped without litestream);
// - a real file system that fills up (a tmpfs mounted by the test, as root; skipped where it
//   cannot mount): the clear answer, reads that keep serving, writes that resume once space is
//   freed, nothing acknowledged lost, also across a restart.
#include <fcntl.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "client/lib/client.h"
#include "gtest/gtest.h"
#include "tests/client/lib/acked_traffic.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/files.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/run_dynamem.h"
#include "tests/testing/spawn.h"

namespace dynamem {
namespace {

using testing::Dynamemd;
using testing::PendulumSession;
using testing::RunResult;

// Runs `command` in a shell with its output in `dir`/stdout and `dir`/stderr.
RunResult Shell(const std::string& dir, const std::string& command) {
  const std::string out = dir + "/stdout", err = dir + "/stderr";
  const int status = std::system(absl::StrCat(command, " >", out, " 2>", err).c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, testing::Slurp(out), testing::Slurp(err)};
}

std::string DynamemdBinary() { return testing::BinaryDir() + "/dynamemd"; }

// A program in a process group of its own, its output in a file; SIGKILLed as a group (the
// npm package's litestream is a node launcher with the binary as its child) by Kill or the
// destructor.
class Background {
 public:
  Background(std::vector<std::string> args, const std::string& log) {
    absl::StatusOr<pid_t> pid =
        testing::SpawnLogged(std::move(args), log, /*append=*/true, /*new_group=*/true);
    if (pid.ok()) pid_ = *pid;
  }
  ~Background() { Kill(); }
  bool started() const { return pid_ > 0; }
  void Kill() {
    if (pid_ <= 0) return;
    kill(-pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
};

class ReliabilityTest : public testing::AckedTrafficTest {
 protected:
  // Two sessions under a robot and two loggers ("arm" takes a robot's steps and a logger's
  // batches at once).
  void StartTraffic() {
    std::unique_ptr<Client> client = Connect();
    ASSERT_NE(client, nullptr);
    ASSERT_TRUE(client->CreateSession("arm", PendulumSession(v1::ALGORITHM_SARSA)).ok());
    ASSERT_TRUE(client->CreateSession("logs", PendulumSession(v1::ALGORITHM_NONE)).ok());
    StartWorker("arm", "robot", /*robot=*/true, 1);
    StartWorker("arm", "logger-a", /*robot=*/false, 2);
    StartWorker("logs", "logger-b", /*robot=*/false, 3);
  }

  // A daemon on the database `db_dir`/dynamem.db, and a client of it.
  std::unique_ptr<Client> StartOn(const std::string& db_dir, std::unique_ptr<Dynamemd>* daemon) {
    absl::StatusOr<std::unique_ptr<Dynamemd>> started = Dynamemd::Start(db_dir);
    EXPECT_TRUE(started.ok()) << started.status();
    if (!started.ok()) return nullptr;
    *daemon = *std::move(started);
    ClientOptions options;
    options.address = (*daemon)->address();
    absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
    EXPECT_TRUE(client.ok()) << client.status();
    return client.ok() ? *std::move(client) : nullptr;
  }

  static size_t Total(const std::map<std::string, std::vector<std::string>>& acked) {
    size_t n = 0;
    for (const auto& [session, keys] : acked) n += keys.size();
    return n;
  }
};

TEST_F(ReliabilityTest, ABackupUnderTrafficHoldsEveryTransitionAcknowledgedBeforeIt) {
  Begin("reliability_test");
  ASSERT_NO_FATAL_FAILURE(StartTraffic());
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const std::map<std::string, std::vector<std::string>> acked = Acknowledged();
  const std::string backup = dir_ + "/backup.db";
  const RunResult taken =
      testing::RunDynamem(dir_, absl::StrCat("backup --server ", address_, " --out ", backup));
  ASSERT_EQ(taken.exit_code, 0) << taken.err;
  EXPECT_TRUE(absl::StrContains(taken.out, "wrote " + backup)) << taken.out;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // traffic after the backup
  StopWorkers();
  ASSERT_FALSE(HasFailure());

  // Never over the database of a running daemon.
  const RunResult over_live = Shell(
      dir_, absl::StrCat(DynamemdBinary(), " --restore_backup ", backup, " --db ", daemon_->db()));
  EXPECT_EQ(over_live.exit_code, 1);
  EXPECT_TRUE(absl::StrContains(over_live.err, "in use")) << over_live.err;
  // Nor from a file that is not a sound dynamem database.
  const std::string restored = dir_ + "/restored";
  std::filesystem::create_directories(restored);
  { std::ofstream(dir_ + "/garbage.db") << "not a database"; }
  const RunResult garbage = Shell(dir_, absl::StrCat(DynamemdBinary(), " --restore_backup ", dir_,
                                                     "/garbage.db --db ", restored, "/dynamem.db"));
  EXPECT_EQ(garbage.exit_code, 1);
  EXPECT_FALSE(std::filesystem::exists(restored + "/dynamem.db"));

  const RunResult installed = Shell(dir_, absl::StrCat(DynamemdBinary(), " --restore_backup ",
                                                       backup, " --db ", restored, "/dynamem.db"));
  ASSERT_EQ(installed.exit_code, 0) << installed.err;
  std::unique_ptr<Dynamemd> daemon;
  std::unique_ptr<Client> client = StartOn(restored, &daemon);
  ASSERT_NE(client, nullptr);
  EXPECT_EQ(CountLost(*client, acked), 0u);
  std::cout << "backup: " << Total(acked) << " transitions acknowledged before the backup, "
            << std::filesystem::file_size(backup) << " bytes\n";
}

TEST_F(ReliabilityTest, ALitestreamReplicaHoldsEveryAcknowledgedTransitionAfterSigkill) {
  const std::string litestream = "litestream";
  const RunResult version =
      Shell(testing::TestDir("reliability_test"), absl::StrCat(litestream, " version"));
  if (version.exit_code != 0 || !absl::StartsWith(version.out, "v")) {
    GTEST_SKIP() << "no working litestream on PATH (deploy/install-deps.sh installs it from the "
                 << "npm package @flydotio/litestream): `litestream version` printed '"
                 << version.out << version.err << "'";
  }
  Begin("reliability_test");
  const std::string config = dir_ + "/litestream.yml";
  {
    // deploy/litestream.yml's settings, with a file replica in the test's folder.
    std::ofstream(config) << "dbs:\n"
                          << "  - path: " << daemon_->db() << "\n"
                          << "    monitor-interval: 100ms\n"
                          << "    replicas:\n"
                          << "      - type: file\n"
                          << "        path: " << dir_ << "/replica\n"
                          << "        sync-interval: 200ms\n";
  }
  Background replicate({litestream, "replicate", "-config", config}, dir_ + "/litestream.log");
  ASSERT_TRUE(replicate.started());
  ASSERT_NO_FATAL_FAILURE(StartTraffic());
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  daemon_->Kill();
  const std::map<std::string, std::vector<std::string>> acked = Acknowledged();
  // Litestream ships the WAL the killed daemon left within its sync interval; a machine lost
  // with the daemon loses what it had not shipped yet (docs/reliability.md).
  std::this_thread::sleep_for(std::chrono::milliseconds(2000));
  replicate.Kill();
  StopWorkers();

  const std::string restored = dir_ + "/restored";
  std::filesystem::create_directories(restored);
  const RunResult restore =
      Shell(dir_, absl::StrCat(litestream, " restore -config ", config, " -o ", restored,
                               "/dynamem.db ", daemon_->db()));
  ASSERT_EQ(restore.exit_code, 0) << restore.err << testing::Slurp(dir_ + "/litestream.log");
  std::unique_ptr<Dynamemd> daemon;
  std::unique_ptr<Client> client = StartOn(restored, &daemon);
  ASSERT_NE(client, nullptr);
  EXPECT_EQ(CountLost(*client, acked), 0u);
  std::cout << "litestream: " << Total(acked) << " transitions acknowledged before SIGKILL\n";
}

// Batches of 8 pendulum transitions under one client id, with what was acknowledged, resent on
// a new stream after a refusal.
class BatchSender {
 public:
  BatchSender(const Client& client, std::string session) : client_(client), session_(session) {}
  // Sends the next batch (and every unacknowledged one first, on a new stream after a
  // refusal) and, with `wait`, waits for its acknowledgement; the stream's error, if any.
  absl::Status Next(bool wait = true) {
    if (stream_ == nullptr) {
      absl::StatusOr<std::unique_ptr<IngestStream>> s =
          client_.OpenIngest(SessionName(session_), "filler");
      if (!s.ok()) return s.status();
      stream_ = *std::move(s);
      for (const auto& [number, batch] : unacknowledged_) {
        if (absl::Status sent = stream_->Send(number, batch); !sent.ok()) return Broken(sent);
      }
    }
    std::vector<v1::Transition> batch = testing::PendulumTransitions(8, ++sequence_);
    unacknowledged_[sequence_] = batch;
    if (absl::Status sent = stream_->Send(sequence_, batch); !sent.ok()) return Broken(sent);
    if (wait) {
      if (absl::Status durable = stream_->WaitDurable(sequence_); !durable.ok()) {
        return Broken(durable);
      }
    }
    for (auto it = unacknowledged_.begin();
         it != unacknowledged_.end() && it->first <= stream_->durable_sequence();) {
      for (const v1::Transition& t : it->second) acked_.push_back(testing::Key(t));
      it = unacknowledged_.erase(it);
    }
    return absl::OkStatus();
  }
  const std::vector<std::string>& acked() const { return acked_; }

 private:
  absl::Status Broken(const absl::Status& status) {
    stream_.reset();
    return status;
  }
  const Client& client_;
  const std::string session_;
  std::unique_ptr<IngestStream> stream_;
  uint64_t sequence_ = 0;
  std::map<uint64_t, std::vector<v1::Transition>> unacknowledged_;
  std::vector<std::string> acked_;
};

// Writes `filler` until the file system it is on is full.
void FillTheFileSystem(const std::string& filler) {
  const int fd = open(filler.c_str(), O_WRONLY | O_CREAT, 0600);
  ASSERT_GE(fd, 0);
  const std::string block(1 << 16, 'x');
  while (write(fd, block.data(), block.size()) > 0) {
  }
  EXPECT_EQ(errno, ENOSPC);
  close(fd);
}

// Batches keep coming without waiting for their acknowledgements, as a logger sends them: the
// stream ends with the failed commit's status at the next batch (a client that waits for the
// failed batch's acknowledgement instead waits until its timeout). That status, OK if 10000
// batches were taken.
absl::Status SendUntilRefused(BatchSender& logger) {
  absl::Status full;
  for (int i = 0; i < 10000 && full.ok(); ++i) {
    full = logger.Next(/*wait=*/false);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return full;
}

// The next batch, retried every 100 ms for up to 20 s: its last status.
absl::Status ResumeWithin20s(BatchSender& logger) {
  absl::Status resumed = absl::UnknownError("not tried");
  for (const absl::Time deadline = absl::Now() + absl::Seconds(20);
       !resumed.ok() && absl::Now() < deadline;) {
    resumed = logger.Next();
    if (!resumed.ok()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return resumed;
}

// On a full disk, reads serve: the sessions listed, session "logs" with `acked` transitions at
// least and predicting; a write is refused with a status, never a crash.
void ExpectReadsServedAndWritesRefused(const Client& client, BatchSender& logger, size_t acked,
                                       testing::Dynamemd& daemon) {
  EXPECT_TRUE(client.ListSessions().ok());
  absl::StatusOr<v1::Stats> stats = client.GetStats(SessionName("logs"));
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_GE(stats->logged_transitions(), acked);
  v1::PredictQuery query;
  query.add_state(0.1);
  query.add_state(-0.5);
  query.set_action(1);
  EXPECT_TRUE(client.Predict(SessionName("logs"), {query}).ok());
  const absl::Status refused = logger.Next();
  EXPECT_FALSE(refused.ok());
  EXPECT_TRUE(absl::IsUnavailable(refused) || absl::IsResourceExhausted(refused)) << refused;
  EXPECT_TRUE(daemon.Running());
}

TEST_F(ReliabilityTest, AFullFileSystemAnswersClearlyKeepsServingReadsAndResumes) {
  const std::string dir = testing::TestDir("reliability_test");
  const std::string fs = dir + "/fs";
  std::filesystem::create_directories(fs);
  if (geteuid() != 0) GTEST_SKIP() << "mounting a tmpfs needs root";
  if (mount("tmpfs", fs.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, "size=16m,mode=0700") != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs at " << fs << ": " << std::strerror(errno);
  }
  struct Unmount {
    std::string path;
    ~Unmount() { umount2(path.c_str(), MNT_DETACH); }
  } unmount{fs};
  Begin("reliability_test", {}, fs);
  std::unique_ptr<Client> client = Connect();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->CreateSession("logs", PendulumSession(v1::ALGORITHM_NONE)).ok());
  BatchSender logger(*client, "logs");
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(logger.Next().ok());

  // Fill the file system, then write until the daemon cannot.
  const std::string filler = fs + "/filler";
  ASSERT_NO_FATAL_FAILURE(FillTheFileSystem(filler));
  const absl::Status full = SendUntilRefused(logger);
  ASSERT_FALSE(full.ok()) << "the daemon took 10000 batches on a full file system";
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted) << full << daemon_->log();
  EXPECT_TRUE(absl::StrContains(full.message(), "full")) << full;
  const size_t acked_while_full = logger.acked().size();
  ASSERT_NO_FATAL_FAILURE(
      ExpectReadsServedAndWritesRefused(*client, logger, acked_while_full, *daemon_));

  // Space again: the session is reloaded within a second or so, the resent batches are stored.
  std::filesystem::remove(filler);
  const absl::Status resumed = ResumeWithin20s(logger);
  ASSERT_TRUE(resumed.ok()) << resumed;
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(logger.Next().ok());

  const std::map<std::string, std::vector<std::string>> acked = {{"logs", logger.acked()}};
  EXPECT_EQ(CountLost(*client, acked), 0u);
  client.reset();
  const int port = daemon_->port();
  EXPECT_EQ(daemon_->Stop(), 0);
  ASSERT_NO_FATAL_FAILURE(Start(port));
  client = Connect();
  ASSERT_NE(client, nullptr);
  EXPECT_EQ(CountLost(*client, acked), 0u);
  client.reset();
  EXPECT_EQ(daemon_->Stop(), 0);  // before the file system goes
  std::cout << "disk full: answered '" << full << "'; " << acked_while_full
            << " transitions acknowledged before, " << logger.acked().size()
            << " in all, none lost\n";
}

}  // namespace
}  // namespace dynamem
