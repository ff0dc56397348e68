// A bounded load on the real daemon over loopback: Control loops at 100 Hz each over 8 SARSA
// pendulum sessions, beside an Ingest stream, a Predict caller and a snapshot taker, with idle
// Control streams held open and an abusive client that runs into the limits (sessions, message
// size, bad requests) all along. Every call of the well-behaved clients must succeed, the
// abusive client must get exactly the refusals it asks for, and the daemon's RSS must stay
// bounded. Prints p50 and p99 per RPC and the RSS.
//
// Short by default (16 loops, 100 idle streams, 5 s); DYNAMEM_LOAD_CLIENTS,
// DYNAMEM_LOAD_IDLE_STREAMS and DYNAMEM_LOAD_SECONDS give the full size (64, 1000, 60).
// DYNAMEM_LOAD_WITHOUT, a comma-separated list of parts (ingest, predict, snapshots, abusive,
// sessions_past_limit, large_messages), leaves them out, to see what each costs the loops.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "core/sim/pendulum.h"
#include "dynamem/v1/dynamem.grpc.pb.h"
#include "grpcpp/create_channel.h"
#include "gtest/gtest.h"
#include "tests/testing/daemon_test.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using Clock = std::chrono::steady_clock;
using testing::PendulumSession;
using testing::PendulumStartRequest;
using testing::PendulumStepRequest;
using testing::PendulumTransitions;
using testing::Ref;

constexpr int kSessions = 8;
constexpr int kMaxSessions = 12;  // the abusive client fills the rest

int EnvInt(const char* name, int fallback) {
  const char* value = std::getenv(name);
  return value != nullptr && *value != '\0' ? std::atoi(value) : fallback;
}

// The daemon's resident set, bytes.
int64_t RssBytes(pid_t pid) {
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  }
  return -1;
}

// The CPU time the daemon has used, seconds (user and system, from /proc/PID/stat).
double CpuSeconds(pid_t pid) {
  std::ifstream stat(absl::StrCat("/proc/", pid, "/stat"));
  std::string line;
  std::getline(stat, line);
  // The fields after the command's closing parenthesis; utime and stime are the 12th and 13th.
  std::istringstream fields(line.substr(line.rfind(')') + 2));
  std::string field;
  double ticks = 0;
  for (int i = 1; i <= 13 && fields >> field; ++i) {
    if (i >= 12) ticks += std::stod(field);
  }
  return ticks / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// The machine's load averages over 1, 5 and 15 minutes, as /proc/loadavg gives them.
std::string LoadAverage() {
  std::ifstream loadavg("/proc/loadavg");
  std::string one, five, fifteen;
  loadavg >> one >> five >> fifteen;
  return absl::StrCat(one, " ", five, " ", fifteen);
}

// Latencies per RPC, microseconds, and the calls that failed unexpectedly.
class Record {
 public:
  void Add(const std::string& rpc, double us) {
    absl::MutexLock lock(&mu_);
    latencies_[rpc].push_back(us);
  }
  void Fail(const std::string& what) {
    absl::MutexLock lock(&mu_);
    if (failures_.size() < 20) failures_.push_back(what);
    ++failed_;
  }
  int failed() {
    absl::MutexLock lock(&mu_);
    return failed_;
  }
  std::vector<std::string> failures() {
    absl::MutexLock lock(&mu_);
    return failures_;
  }
  // rpc -> (count, p50, p99).
  std::map<std::string, std::vector<double>> Summary() {
    absl::MutexLock lock(&mu_);
    std::map<std::string, std::vector<double>> out;
    for (auto& [rpc, v] : latencies_) {
      std::sort(v.begin(), v.end());
      const auto at = [&](double q) { return v[std::min(v.size() - 1, size_t(q * v.size()))]; };
      out[rpc] = {double(v.size()), at(0.5), at(0.99)};
    }
    return out;
  }

 private:
  absl::Mutex mu_;
  std::map<std::string, std::vector<double>> latencies_ ABSL_GUARDED_BY(mu_);
  std::vector<std::string> failures_ ABSL_GUARDED_BY(mu_);
  int failed_ ABSL_GUARDED_BY(mu_) = 0;
};

double MicrosSince(Clock::time_point start) {
  return std::chrono::duration<double, std::micro>(Clock::now() - start).count();
}

class LoadTest : public testing::DaemonTest {
 protected:
  LoadTest() : DaemonTest("load_test") {}

  using ControlStream = grpc::ClientReaderWriter<v1::ControlRequest, v1::ControlResponse>;

  // Restarts dynamemd with the limits the abusive client runs into and creates the SARSA
  // sessions s0... of the well-behaved clients.
  void StartWithSessions() {
    ASSERT_EQ(daemon_->Stop(), 0);
    Start({absl::StrCat("--max_sessions=", kMaxSessions), "--max_receive_message_bytes=1048576"});
    for (int s = 0; s < kSessions; ++s) {
      grpc::ClientContext context;
      v1::CreateSessionRequest request;
      request.set_name(absl::StrCat("s", s));
      *request.mutable_options() = PendulumSession(v1::ALGORITHM_SARSA, 7 + s);
      v1::Session session;
      ASSERT_TRUE(stub_->CreateSession(&context, request, &session).ok());
    }
  }

  // Several channels (connections), as several machines would use.
  void ConnectChannels() {
    for (int c = 0; c < 8; ++c) {
      grpc::ChannelArguments args;
      args.SetInt("grpc.channel_id", c);  // a connection of its own
      stubs_.push_back(v1::Dynamem::NewStub(
          grpc::CreateCustomChannel(daemon_->address(), grpc::InsecureChannelCredentials(), args)));
    }
  }

  // Idle streams: opened, then silent until CloseIdleStreams.
  void OpenIdleStreams(int n) {
    for (int i = 0; i < n; ++i) {
      idle_contexts_.push_back(std::make_unique<grpc::ClientContext>());
      idle_.push_back(stubs_[i % stubs_.size()]->Control(idle_contexts_.back().get()));
    }
  }
  void CloseIdleStreams() {
    for (size_t i = 0; i < idle_.size(); ++i) idle_contexts_[i]->TryCancel();
    for (auto& stream : idle_) stream->Finish();
  }

  // Client `c` of `clients`' Control loop at 100 Hz until end_: episodes of 200 steps on one
  // stream. Each robot has a clock of its own: the loops' ticks are spread over the period, not
  // all at once.
  void ControlLoop(int c, int clients) {
    const PendulumDynamics dynamics = *PendulumDynamics::Create({});
    const std::string session = absl::StrCat("s", c % kSessions);
    grpc::ClientContext context;
    auto stream = stubs_[c % stubs_.size()]->Control(&context);
    uint64_t step = 0;
    Clock::time_point tick = start_ + std::chrono::microseconds(10000 * c / clients);
    while (Clock::now() < end_) {
      double state[2] = {3.0, 0.0};
      const std::string first = step == 0 ? session : "";  // the stream's first message
      v1::ControlRequest request =
          PendulumStartRequest(first, absl::StrCat("robot-", c), ++step, state);
      for (int k = 0; k <= 200 && Clock::now() < end_; ++k) {
        tick += std::chrono::milliseconds(10);  // 100 Hz
        std::this_thread::sleep_until(tick);
        v1::ControlResponse response;
        const Clock::time_point start = Clock::now();
        if (!(stream->Write(request) && stream->Read(&response))) {
          record_.Fail(
              absl::StrCat("Control of robot-", c, " broke: ", stream->Finish().error_message()));
          return;
        }
        record_.Add("Control", MicrosSince(start));
        if (response.action() < 0) break;  // the episode ended
        request = PendulumStepRequest(dynamics, ++step, response.action(), state);
        request.set_truncated(k == 199);
      }
    }
    stream->WritesDone();
    if (grpc::Status s = stream->Finish(); !s.ok()) {
      record_.Fail(absl::StrCat("Control of robot-", c, ": ", s.error_message()));
    }
  }

  // Ingest: batches of 50 every 100 ms, on one stream per session in turn.
  void IngestLoop() {
    uint64_t sequence = 0;
    while (Clock::now() < end_) {
      grpc::ClientContext context;
      auto stream = stubs_[0]->Ingest(&context);
      v1::IngestRequest request;
      *request.mutable_session() = Ref(absl::StrCat("s", sequence % kSessions));
      request.set_client_id(absl::StrCat("logger-", sequence % kSessions));
      request.set_sequence(sequence / kSessions + 1);
      for (const v1::Transition& t : PendulumTransitions(50, sequence)) {
        *request.add_transitions() = t;
      }
      ++sequence;
      const Clock::time_point start = Clock::now();
      v1::IngestResponse ack;
      if (!(stream->Write(request) && stream->Read(&ack))) {
        record_.Fail(absl::StrCat("Ingest: ", stream->Finish().error_message()));
        return;
      }
      record_.Add("Ingest", MicrosSince(start));
      stream->WritesDone();
      if (grpc::Status s = stream->Finish(); !s.ok()) record_.Fail("Ingest: " + s.error_message());
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }

  // Predict: 20 queries every 20 ms.
  void PredictLoop() {
    for (int i = 0; Clock::now() < end_; ++i) {
      grpc::ClientContext context;
      v1::PredictRequest request;
      *request.mutable_session() = Ref(absl::StrCat("s", i % kSessions));
      for (int q = 0; q < 20; ++q) {
        v1::PredictQuery* query = request.add_queries();
        query->add_state(-3 + 0.3 * q);
        query->add_state(1.0);
        query->set_action(q % 3);
      }
      v1::PredictResponse response;
      const Clock::time_point start = Clock::now();
      if (grpc::Status s = stubs_[1]->Predict(&context, request, &response); !s.ok()) {
        record_.Fail("Predict: " + s.error_message());
      } else {
        record_.Add("Predict", MicrosSince(start));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }

  // Snapshots: one of a session every second, deleted again.
  void SnapshotLoop() {
    for (int i = 0; Clock::now() < end_; ++i) {
      v1::CreateSnapshotRequest request;
      *request.mutable_session() = Ref(absl::StrCat("s", i % kSessions));
      request.set_name(absl::StrCat("snap-", i));
      v1::Snapshot snapshot;
      grpc::ClientContext context;
      const Clock::time_point start = Clock::now();
      if (grpc::Status s = stubs_[2]->CreateSnapshot(&context, request, &snapshot); !s.ok()) {
        record_.Fail("CreateSnapshot: " + s.error_message());
        continue;
      }
      record_.Add("CreateSnapshot", MicrosSince(start));
      grpc::ClientContext del;
      v1::DeleteSnapshotRequest d;
      d.set_snapshot(request.name());
      v1::DeleteSnapshotResponse r;
      if (grpc::Status s = stubs_[2]->DeleteSnapshot(&del, d, &r); !s.ok()) {
        record_.Fail("DeleteSnapshot: " + s.error_message());
      }
      std::this_thread::sleep_for(std::chrono::seconds(1));
    }
  }

  // The abusive client: sessions past the limit, messages past the receive limit, bad steps,
  // every 50 ms until end_.
  void AbusiveClient() {
    for (int i = 0; Clock::now() < end_; ++i) {
      if (Runs("sessions_past_limit")) SessionsPastTheLimit();
      if (Runs("large_messages")) AMessagePastTheReceiveLimit();
      ABadStep(i);
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  // Counts a refusal of `code`, or records the status as a failure of the abusive client.
  void ExpectRefused(const grpc::Status& s, grpc::StatusCode code, const char* what) {
    if (s.error_code() == code) {
      ++refused_;
    } else {
      record_.Fail(
          absl::StrCat("abusive ", what, ": got ", s.error_code(), " ", s.error_message()));
    }
  }
  // Creates sessions up to the limit and one past it, which is refused; deletes them again.
  void SessionsPastTheLimit() {
    for (int n = kSessions; n <= kMaxSessions; ++n) {
      grpc::ClientContext context;
      v1::CreateSessionRequest request;
      request.set_name(absl::StrCat("abuse-", n));
      *request.mutable_options() = PendulumSession(v1::ALGORITHM_NONE);
      v1::Session session;
      const grpc::Status s = stubs_[3]->CreateSession(&context, request, &session);
      if (n == kMaxSessions) ExpectRefused(s, grpc::StatusCode::RESOURCE_EXHAUSTED, "session");
    }
    for (int n = kSessions; n < kMaxSessions; ++n) {
      grpc::ClientContext context;
      v1::DeleteSessionRequest request;
      *request.mutable_session() = Ref(absl::StrCat("abuse-", n));
      v1::DeleteSessionResponse response;
      stubs_[3]->DeleteSession(&context, request, &response);
    }
  }
  void AMessagePastTheReceiveLimit() {
    grpc::ClientContext context;
    v1::CreateSessionRequest request;
    request.set_name(std::string(2 << 20, 'x'));
    v1::Session session;
    ExpectRefused(stubs_[3]->CreateSession(&context, request, &session),
                  grpc::StatusCode::RESOURCE_EXHAUSTED, "message");
  }
  // A Control stream of client abuser-`i` whose first step has a NaN state.
  void ABadStep(int i) {
    grpc::ClientContext context;
    auto stream = stubs_[3]->Control(&context);
    v1::ControlRequest request;
    *request.mutable_session() = Ref("s0");
    request.set_client_id(absl::StrCat("abuser-", i));
    request.set_step(1);
    request.set_episode_start(true);
    request.add_state(NAN);
    request.add_state(0);
    v1::ControlResponse response;
    stream->Write(request);
    stream->Read(&response);
    ExpectRefused(stream->Finish(), grpc::StatusCode::INVALID_ARGUMENT, "step");
  }

  // Runs `clients` Control loops and the other clients for `seconds`, each on a thread.
  void RunClients(int clients, int seconds) {
    start_ = Clock::now();
    end_ = start_ + std::chrono::seconds(seconds);
    std::vector<std::thread> threads;
    for (int c = 0; c < clients; ++c) {
      threads.emplace_back([this, c, clients] { ControlLoop(c, clients); });
    }
    if (Runs("ingest")) threads.emplace_back([this] { IngestLoop(); });
    if (Runs("predict")) threads.emplace_back([this] { PredictLoop(); });
    if (Runs("snapshots")) threads.emplace_back([this] { SnapshotLoop(); });
    if (Runs("abusive")) threads.emplace_back([this] { AbusiveClient(); });
    for (std::thread& t : threads) t.join();
  }

  // p50 and p99 per RPC, the refusals and the daemon's RSS.
  void PrintReport(int clients, int idle_streams, int seconds, int64_t rss_before,
                   int64_t rss_after, double cpu_seconds) {
    std::cout << "load: " << clients << " Control loops at 100 Hz, " << idle_streams
              << " idle streams, " << seconds << " s; load average at the end " << LoadAverage()
              << "\n";
    const auto summary = record_.Summary();
    for (const auto& [rpc, s] : summary) {
      std::cout << "  " << rpc << ": " << s[0] << " calls, p50 " << s[1] << " us, p99 " << s[2]
                << " us\n";
    }
    const auto control = summary.find("Control");
    const double steps = control == summary.end() ? 0 : control->second[0];
    std::cout << "  abusive client refused as expected " << refused_.load() << " times\n";
    std::cout << "  daemon RSS " << rss_before / (1 << 20) << " MiB before, "
              << rss_after / (1 << 20) << " MiB after\n";
    std::cout << "  daemon CPU " << cpu_seconds << " s (" << cpu_seconds / seconds << " cores), "
              << 1e6 * cpu_seconds / std::max(1.0, steps) << " us per Control step" << std::endl;
  }

  // Reads DYNAMEM_LOAD_WITHOUT into without_; false (with a failure) for a part it does not know.
  bool ReadParts() {
    const char* value = std::getenv("DYNAMEM_LOAD_WITHOUT");
    if (value == nullptr) return true;
    for (absl::string_view part : absl::StrSplit(value, ',', absl::SkipEmpty())) {
      if (!kParts.contains(part)) {
        ADD_FAILURE() << "DYNAMEM_LOAD_WITHOUT: no part '" << part << "'";
        return false;
      }
      without_.insert(std::string(part));
    }
    return true;
  }
  bool Runs(absl::string_view part) const { return !without_.contains(part); }

  static inline const absl::flat_hash_set<absl::string_view> kParts = {
      "ingest", "predict", "snapshots", "abusive", "sessions_past_limit", "large_messages"};
  absl::flat_hash_set<std::string> without_;
  std::vector<std::unique_ptr<v1::Dynamem::Stub>> stubs_;
  std::vector<std::unique_ptr<grpc::ClientContext>> idle_contexts_;
  std::vector<std::unique_ptr<ControlStream>> idle_;
  Record record_;
  std::atomic<int> refused_{0};
  Clock::time_point start_;
  Clock::time_point end_;
};

TEST_F(LoadTest, ManyClientsWithinTheLimits) {
  const int clients = EnvInt("DYNAMEM_LOAD_CLIENTS", 16);
  const int idle_streams = EnvInt("DYNAMEM_LOAD_IDLE_STREAMS", 100);
  const int seconds = EnvInt("DYNAMEM_LOAD_SECONDS", 5);
  ASSERT_TRUE(ReadParts());
  StartWithSessions();
  ASSERT_FALSE(HasFailure());
  ConnectChannels();
  const int64_t rss_before = RssBytes(daemon_->pid());
  OpenIdleStreams(idle_streams);
  const double cpu_before = CpuSeconds(daemon_->pid());
  RunClients(clients, seconds);
  const double cpu_seconds = CpuSeconds(daemon_->pid()) - cpu_before;
  const int64_t rss_after = RssBytes(daemon_->pid());
  CloseIdleStreams();
  PrintReport(clients, idle_streams, seconds, rss_before, rss_after, cpu_seconds);

  EXPECT_EQ(record_.failed(), 0) << ::testing::PrintToString(record_.failures());
  if (Runs("abusive")) {
    EXPECT_GT(refused_.load(), 0);
  }
  const auto summary = record_.Summary();
  ASSERT_TRUE(summary.count("Control"));
  // No loop stalled: each made a tenth of its ticks at least, on a machine shared with builds.
  EXPECT_GT(summary.at("Control")[0], 10.0 * clients * seconds);
  // Bounded: the memories of 8 pendulum sessions and the streams, far below a GiB.
  EXPECT_LT(rss_after, int64_t{1} << 30);
  EXPECT_EQ(daemon_->Stop(), 0) << daemon_->log();
}

}  // namespace
}  // namespace dynamem
