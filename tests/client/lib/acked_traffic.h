// The traffic of the end-to-end reliability tests against the real dynamemd: robots (a
// dynamem::ControlLoop on the pendulum simulator) and loggers (a dynamem::IngestStream of random
// pendulum transitions), each on a thread, that reconnect and resend after every break as the
// client library's contracts say and record what the daemon acknowledged as durable; and the
// check that a daemon's exports hold each acknowledged transition. A fixture for
// crash_loop_test and reliability_test; each test owns one daemon (restartable on its port).
#ifndef DYNAMEM_TESTS_CLIENT_LIB_ACKED_TRAFFIC_H_
#define DYNAMEM_TESTS_CLIENT_LIB_ACKED_TRAFFIC_H_

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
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

namespace dynamem::testing {

// The longest a client waits for the daemon to come back before the test fails.
inline constexpr absl::Duration kReconnectDeadline = absl::Seconds(60);

// A transition as its bytes (state, action, reward, next state: the terminal flag aside), to
// find it in an export.
inline std::string Key(const double state[2], int action, double reward, const double next[2]) {
  std::string key(6 * sizeof(double), '\0');
  const double values[6] = {state[0], state[1], static_cast<double>(action),
                            reward,   next[0],  next[1]};
  std::memcpy(key.data(), values, sizeof(values));
  return key;
}
inline std::string Key(const v1::Transition& t) {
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

class AckedTrafficTest : public ::testing::Test {
 protected:
  struct Worker {
    std::string session;
    std::string client_id;
    AckLog acks;
    std::thread thread;
  };

  // Starts the daemon on `daemon_dir` (default: the test's folder, `prefix`_TEST_PID) with
  // `extra` flags besides --checkpoint_interval_s 1; every restart listens where it did.
  void Begin(absl::string_view prefix, std::vector<std::string> extra = {},
             std::string daemon_dir = "") {
    dir_ = testing::TestDir(prefix);
    daemon_dir_ = daemon_dir.empty() ? dir_ : std::move(daemon_dir);
    extra_ = std::move(extra);
    Start(0);
    address_ = daemon_->address();
  }
  void TearDown() override {
    StopWorkers();
    daemon_.reset();
    if (!HasFailure() && !dir_.empty()) std::filesystem::remove_all(dir_);
  }

  void Start(int port) {
    std::vector<std::string> flags = {"--checkpoint_interval_s", "1"};
    flags.insert(flags.end(), extra_.begin(), extra_.end());
    absl::StatusOr<std::unique_ptr<Dynamemd>> daemon = Dynamemd::Start(daemon_dir_, port, flags);
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    daemon_ = *std::move(daemon);
  }

  // A robot (ControlLoop) or a logger (IngestStream) of `session` under `client_id`, on a
  // thread of its own, seeded.
  void StartWorker(const std::string& session, const std::string& client_id, bool robot,
                   uint64_t seed) {
    auto w = std::make_unique<Worker>();
    w->session = session;
    w->client_id = client_id;
    Worker* worker = w.get();
    w->thread = robot ? std::thread([this, worker, seed] { Robot(worker, seed); })
                      : std::thread([this, worker, seed] { Logger(worker, seed); });
    workers_.push_back(std::move(w));
  }
  void StopWorkers() {
    stop_ = true;
    for (auto& w : workers_) {
      if (w->thread.joinable()) w->thread.join();
    }
  }
  // Every transition acknowledged so far, by session.
  std::map<std::string, std::vector<std::string>> Acknowledged() const {
    std::map<std::string, std::vector<std::string>> acked;
    for (const auto& w : workers_) {
      std::vector<std::string> keys = w->acks.Acknowledged();
      acked[w->session].insert(acked[w->session].end(), keys.begin(), keys.end());
    }
    return acked;
  }
  // The acknowledged transitions of `acked` that `client`'s export of each session lacks, and
  // a failure naming each such session.
  size_t CountLost(const Client& client,
                   const std::map<std::string, std::vector<std::string>>& acked) {
    size_t lost = 0;
    for (const auto& [session, keys] : acked) {
      const std::map<std::string, int> counts = ExportCounts(client, session);
      size_t missing = 0;
      for (const std::string& key : keys) missing += counts.count(key) == 0 ? 1 : 0;
      EXPECT_EQ(missing, 0u) << session << ": " << missing << " of " << keys.size()
                             << " acknowledged transitions are missing";
      lost += missing;
    }
    return lost;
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
  std::string daemon_dir_;
  std::vector<std::string> extra_;
  std::string address_;
  std::unique_ptr<Dynamemd> daemon_;
  std::atomic<bool> stop_{false};
  std::vector<std::unique_ptr<Worker>> workers_;
};

}  // namespace dynamem::testing

#endif  // DYNAMEM_TESTS_CLIENT_LIB_ACKED_TRAFFIC_H_
