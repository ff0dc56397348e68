// A crash loop against the real dynamemd: four clients run through the client library, two
// robots (dynamem::ControlLoop on the pendulum simulator) and two loggers (dynamem::IngestStream
// of random pendulum transitions), against three sessions, while the daemon is killed with
// SIGKILL at random moments and restarted on the same database, again and again. After every
// restart each transition a client had seen acknowledged (a Control step at or below its durable
// watermark, an Ingest batch at or below its durable sequence) must be in its session's export
// exactly once, no transition may be there twice, and every session must answer GetStats and
// Predict. The clients reconnect and resend as the library's contracts say (Reconnect for a
// loop, the unacknowledged batches on a new stream for a logger).
//
// DYNAMEM_CRASH_SEED (the kill moments and the data) and DYNAMEM_CRASH_CYCLES (default 50) set
// the run; it prints cycles, acknowledged and lost transitions and its wall time.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <iterator>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "client/lib/client.h"
#include "client/lib/control_loop.h"
#include "client/lib/ingest_stream.h"
#include "client/lib/session_file.h"
#include "core/sim/pendulum.h"
#include "gtest/gtest.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/test_dir.h"

namespace dynamem {
namespace {

using testing::Dynamemd;
using testing::PendulumReward;
using testing::PendulumSession;

constexpr uint64_t kDefaultSeed = 20261224;
constexpr uint64_t kDefaultCycles = 50;
// The longest a client waits for the daemon to come back before the test fails.
constexpr absl::Duration kReconnectDeadline = absl::Seconds(60);

uint64_t EnvOr(const char* name, uint64_t fallback) {
  const char* value = getenv(name);
  return value != nullptr && *value != '\0' ? strtoull(value, nullptr, 10) : fallback;
}

// A transition as its bytes (state, action, reward, next state: the terminal flag aside), to
// find it in an export.
std::string Key(const double state[2], int action, double reward, const double next[2]) {
  std::string key(6 * sizeof(double), '\0');
  const double values[6] = {state[0], state[1], static_cast<double>(action),
                            reward,   next[0],  next[1]};
  std::memcpy(key.data(), values, sizeof(values));
  return key;
}
std::string Key(const v1::Transition& t) {
  const double state[2] = {t.state(0), t.state(1)}, next[2] = {t.next_state(0), t.next_state(1)};
  return Key(state, t.action(), t.reward(), next);
}

// What a client sent under each of its numbers (a step, a batch), and how far the server has
// acknowledged them durable. Written by the client's thread, read by the test's.
class AckLog {
 public:
  void Sent(uint64_t number, std::vector<std::string> keys) {
    absl::MutexLock lock(&mu_);
    sent_[number] = std::move(keys);
  }
  void Durable(uint64_t number) {
    absl::MutexLock lock(&mu_);
    if (number > durable_) durable_ = number;
  }
  // The transitions sent under numbers up to the durable one.
  std::vector<std::string> Acknowledged() const {
    absl::MutexLock lock(&mu_);
    std::vector<std::string> out;
    for (auto it = sent_.begin(); it != sent_.end() && it->first <= durable_; ++it) {
      out.insert(out.end(), it->second.begin(), it->second.end());
    }
    return out;
  }

 private:
  mutable absl::Mutex mu_;
  std::map<uint64_t, std::vector<std::string>> sent_ ABSL_GUARDED_BY(mu_);
  uint64_t durable_ ABSL_GUARDED_BY(mu_) = 0;
};

class CrashLoopTest : public ::testing::Test {
 protected:
  struct Worker {
    std::string session;
    std::string client_id;
    AckLog acks;
    std::thread thread;
  };

  void SetUp() override {
    dir_ = testing::TestDir("crash_loop_test");
    Start(0);
    address_ = daemon_->address();  // every restart listens there again
  }
  void TearDown() override {
    stop_ = true;
    for (auto& w : workers_) {
      if (w->thread.joinable()) w->thread.join();
    }
    daemon_.reset();
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  void Start(int port) {
    absl::StatusOr<std::unique_ptr<Dynamemd>> daemon =
        Dynamemd::Start(dir_, port, {"--checkpoint_interval_s", "1"});
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    daemon_ = *std::move(daemon);
  }

  std::unique_ptr<Client> Connect() {
    ClientOptions options;
    options.address = address_;  // not daemon_'s: the test's thread replaces it
    options.timeout = absl::Seconds(5);
    const absl::Time deadline = absl::Now() + kReconnectDeadline;
    for (;;) {
      absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
      if (client.ok()) return *std::move(client);
      if (stop_ || absl::Now() > deadline) {
        ADD_FAILURE() << client.status();
        return nullptr;
      }
    }
  }

  // Runs `attempt` until it is not a stream break (the daemon is down or restarting), for at
  // most kReconnectDeadline; false (with a failure) on another error or at the deadline.
  template <typename Attempt>
  bool UntilNoBreak(Attempt attempt, const std::string& what) {
    const absl::Time deadline = absl::Now() + kReconnectDeadline;
    for (;;) {
      const absl::Status s = attempt();
      if (s.ok()) return true;
      if (!IsStreamBreak(s) || absl::Now() > deadline) {
        ADD_FAILURE() << what << ": " << s;
        return false;
      }
      if (stop_) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }

  // A robot: pendulum episodes of 10 to 40 steps from random states under the session's
  // answers, a step every 2 ms or so, through a ControlLoop that reconnects and resends after every
  // break.
  void Robot(Worker* w, uint64_t seed) {
    std::unique_ptr<Client> client = Connect();
    if (client == nullptr) return;
    ControlLoopOptions options;
    options.client_id = w->client_id;
    std::unique_ptr<ControlLoop> loop;
    if (!UntilNoBreak(
            [&]() -> absl::Status {
              absl::StatusOr<std::unique_ptr<ControlLoop>> l =
                  client->OpenControl(SessionName(w->session), options);
              if (l.ok()) loop = *std::move(l);
              return l.status();
            },
            w->client_id + " OpenControl")) {
      return;
    }
    const PendulumDynamics dynamics = *PendulumDynamics::Create({});
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> theta(-M_PI, M_PI), omega(-8, 8);
    // After a break: reconnect, resending; the action to apply comes with the newest resend.
    const auto reconnect = [&](int* action) {
      return UntilNoBreak(
          [&]() -> absl::Status {
            absl::StatusOr<int> a = loop->Reconnect();
            if (a.ok() && action != nullptr) *action = *a >= 0 ? *a : 0;
            return a.status();
          },
          w->client_id + " Reconnect");
    };
    while (!stop_) {
      double state[2] = {theta(rng), omega(rng)};
      absl::StatusOr<int> started = loop->Start(state);
      int action = started.ok() ? *started : -1;
      if (!started.ok() && (!IsStreamBreak(started.status()) || !reconnect(&action))) {
        if (!stop_) ADD_FAILURE() << w->client_id << " Start: " << started.status();
        return;
      }
      const int length = 10 + static_cast<int>(rng() % 31);
      for (int k = 1; k <= length && !stop_; ++k) {
        const double u[1] = {-3.0 + 3.0 * action};
        double next[2];
        ASSERT_TRUE(dynamics.Step(state, u, next).ok());
        const double reward = PendulumReward(next);
        w->acks.Sent(loop->last_step() + 1, {Key(state, action, reward, next)});
        absl::Status s;
        if (k == length) {
          s = loop->End(reward, next, /*terminal=*/false);
        } else {
          absl::StatusOr<int> a = loop->Step(reward, next);
          s = a.status();
          if (a.ok()) action = *a;
        }
        if (!s.ok() && (!IsStreamBreak(s) || !reconnect(k == length ? nullptr : &action))) {
          if (!stop_) ADD_FAILURE() << w->client_id << ": " << s;
          return;
        }
        w->acks.Durable(loop->durable_step());
        state[0] = next[0];
        state[1] = next[1];
        // A robot's sampling interval, shortened: the logs stay small enough to check each cycle.
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
    }
  }

  // A logger: batches of 8 random pendulum transitions every 20 ms or so; after a break it
  // opens a new stream and sends every batch not yet acknowledged again.
  void Logger(Worker* w, uint64_t seed) {
    std::unique_ptr<Client> client = Connect();
    if (client == nullptr) return;
    uint64_t sequence = 0;
    if (!UntilNoBreak(
            [&]() -> absl::Status {
              absl::StatusOr<v1::ClientState> state =
                  client->GetClient(SessionName(w->session), w->client_id);
              if (state.ok()) sequence = state->ingest_last_sequence();
              return state.status();
            },
            w->client_id + " GetClient")) {
      return;
    }
    std::map<uint64_t, std::vector<v1::Transition>> unacknowledged;
    std::unique_ptr<IngestStream> stream;
    uint64_t durable = 0;
    // A new stream with every unacknowledged batch sent again.
    const auto reopen = [&]() -> absl::Status {
      stream.reset();
      absl::StatusOr<std::unique_ptr<IngestStream>> s =
          client->OpenIngest(SessionName(w->session), w->client_id);
      if (!s.ok()) return s.status();
      stream = *std::move(s);
      for (const auto& [number, batch] : unacknowledged) {
        if (absl::Status sent = stream->Send(number, batch); !sent.ok()) return sent;
      }
      return absl::OkStatus();
    };
    if (!UntilNoBreak(reopen, w->client_id + " OpenIngest")) return;
    uint64_t batch_seed = seed << 32;
    while (!stop_) {
      std::vector<v1::Transition> batch = testing::PendulumTransitions(8, batch_seed++);
      std::vector<std::string> keys;
      for (const v1::Transition& t : batch) keys.push_back(Key(t));
      w->acks.Sent(++sequence, std::move(keys));
      unacknowledged[sequence] = batch;
      absl::Status s = stream->Send(sequence, batch);
      if (!s.ok() && (!IsStreamBreak(s) || !UntilNoBreak(reopen, w->client_id + " resend"))) {
        if (!stop_) ADD_FAILURE() << w->client_id << ": " << s;
        return;
      }
      durable = std::max(durable, stream->durable_sequence());
      w->acks.Durable(durable);
      unacknowledged.erase(unacknowledged.begin(), unacknowledged.upper_bound(durable));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }

  // How often each transition of `session` is in its export, or a failure.
  std::map<std::string, int> ExportCounts(const Client& client, const std::string& session) {
    std::map<std::string, int> counts;
    const std::string path = absl::StrCat(dir_, "/", session, ".export");
    absl::StatusOr<uint64_t> exported = client.Export(SessionName(session), path);
    EXPECT_TRUE(exported.ok()) << session << ": " << exported.status();
    if (!exported.ok()) return counts;
    absl::StatusOr<std::unique_ptr<SessionFileReader>> reader = SessionFileReader::Open(path);
    EXPECT_TRUE(reader.ok()) << reader.status();
    if (!reader.ok()) return counts;
    v1::SessionChunk chunk;
    for (;;) {
      absl::StatusOr<bool> next = (*reader)->Next(&chunk);
      EXPECT_TRUE(next.ok()) << next.status();
      if (!next.ok() || !*next) break;
      for (const v1::Transition& t : chunk.transitions().transitions()) ++counts[Key(t)];
    }
    std::filesystem::remove(path);
    return counts;
  }

  std::string dir_;
  std::string address_;
  std::unique_ptr<Dynamemd> daemon_;
  std::atomic<bool> stop_{false};
  std::vector<std::unique_ptr<Worker>> workers_;
};

TEST_F(CrashLoopTest, NoAcknowledgedTransitionIsLostOrDoubledAcrossKills) {
  const uint64_t seed = EnvOr("DYNAMEM_CRASH_SEED", kDefaultSeed);
  const uint64_t cycles = EnvOr("DYNAMEM_CRASH_CYCLES", kDefaultCycles);
  SCOPED_TRACE(absl::StrCat("DYNAMEM_CRASH_SEED=", seed));
  const auto started = std::chrono::steady_clock::now();
  const std::vector<std::string> sessions = {"arm", "cart", "logs"};
  {
    std::unique_ptr<Client> client = Connect();
    ASSERT_NE(client, nullptr);
    ASSERT_TRUE(client->CreateSession("arm", PendulumSession(v1::ALGORITHM_SARSA)).ok());
    ASSERT_TRUE(client->CreateSession("cart", PendulumSession(v1::ALGORITHM_Q_LEARNING)).ok());
    ASSERT_TRUE(client->CreateSession("logs", PendulumSession(v1::ALGORITHM_NONE)).ok());
  }
  // Two robots and two loggers; "arm" takes a robot's steps and a logger's batches at once.
  const struct {
    const char* session;
    const char* client_id;
    bool robot;
  } roles[] = {{"arm", "robot-a", true},
               {"cart", "robot-b", true},
               {"arm", "logger-a", false},
               {"logs", "logger-b", false}};
  for (size_t i = 0; i < std::size(roles); ++i) {
    auto w = std::make_unique<Worker>();
    w->session = roles[i].session;
    w->client_id = roles[i].client_id;
    Worker* worker = w.get();
    const uint64_t worker_seed = seed * 16 + i;
    w->thread = roles[i].robot
                    ? std::thread([this, worker, worker_seed] { Robot(worker, worker_seed); })
                    : std::thread([this, worker, worker_seed] { Logger(worker, worker_seed); });
    workers_.push_back(std::move(w));
  }

  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> pause_ms(50, 900);
  uint64_t acknowledged = 0, cycle = 0;
  std::set<std::string> lost, doubled;  // over all cycles
  for (; cycle < cycles && !HasFailure(); ++cycle) {
    std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms(rng)));
    const int port = daemon_->port();
    daemon_->Kill();
    // Taken while the daemon is down: every acknowledgement in it came from the killed one.
    std::map<std::string, std::vector<std::string>> acked;
    for (const auto& w : workers_) {
      std::vector<std::string> keys = w->acks.Acknowledged();
      acked[w->session].insert(acked[w->session].end(), keys.begin(), keys.end());
    }
    ASSERT_NO_FATAL_FAILURE(Start(port));
    std::unique_ptr<Client> client = Connect();
    ASSERT_NE(client, nullptr);
    acknowledged = 0;
    for (const std::string& session : sessions) {
      const std::map<std::string, int> counts = ExportCounts(*client, session);
      for (const std::string& key : acked[session]) {
        const auto it = counts.find(key);
        const int n = it == counts.end() ? 0 : it->second;
        ++acknowledged;
        if (n == 0) lost.insert(key);
        EXPECT_LE(n, 1) << session << ": an acknowledged transition stored " << n << " times";
      }
      for (const auto& [key, n] : counts) {
        if (n > 1) doubled.insert(key);
      }
      EXPECT_TRUE(lost.empty()) << session << ", cycle " << cycle
                                << ": acknowledged transitions lost";
      absl::StatusOr<v1::Stats> stats = client->GetStats(SessionName(session));
      EXPECT_TRUE(stats.ok()) << session << ": " << stats.status();
      if (stats.ok()) {
        EXPECT_GE(stats->logged_transitions(), acked[session].size()) << session;
      }
      v1::PredictQuery query;
      query.add_state(0.1);
      query.add_state(-0.5);
      query.set_action(1);
      absl::StatusOr<std::vector<v1::Prediction>> predictions =
          client->Predict(SessionName(session), {query});
      EXPECT_TRUE(predictions.ok()) << session << ": " << predictions.status();
    }
    EXPECT_TRUE(doubled.empty()) << "cycle " << cycle << ": transitions stored twice";
  }
  stop_ = true;
  for (auto& w : workers_) w->thread.join();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  for (const auto& w : workers_) {
    std::cout << "crash_loop: " << w->client_id << " on " << w->session << ": "
              << w->acks.Acknowledged().size() << " transitions acknowledged\n";
  }
  std::cout << "crash_loop: seed " << seed << ", cycles " << cycle << ", acked " << acknowledged
            << ", lost " << lost.size() << ", doubled " << doubled.size() << ", wall " << seconds
            << " s\n";
  EXPECT_EQ(cycle, cycles);
}

}  // namespace
}  // namespace dynamem
