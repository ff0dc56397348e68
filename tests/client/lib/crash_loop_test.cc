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
#include <chrono>
#include <cstdint>
#include <cstdlib>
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
#include "client/lib/client.h"
#include "gtest/gtest.h"
#include "tests/client/lib/acked_traffic.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using testing::PendulumSession;

constexpr uint64_t kDefaultSeed = 20261224;
constexpr uint64_t kDefaultCycles = 50;

uint64_t EnvOr(const char* name, uint64_t fallback) {
  const char* value = getenv(name);
  return value != nullptr && *value != '\0' ? strtoull(value, nullptr, 10) : fallback;
}

class CrashLoopTest : public testing::AckedTrafficTest {
 protected:
  void SetUp() override { Begin("crash_loop_test"); }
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
