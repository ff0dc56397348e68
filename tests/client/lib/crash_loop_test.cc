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

  // The three sessions: "arm" (SARSA), "cart" (Q-learning) and "logs" (model only).
  void CreateSessions() {
    std::unique_ptr<Client> client = Connect();
    ASSERT_NE(client, nullptr);
    ASSERT_TRUE(client->CreateSession("arm", PendulumSession(v1::ALGORITHM_SARSA)).ok());
    ASSERT_TRUE(client->CreateSession("cart", PendulumSession(v1::ALGORITHM_Q_LEARNING)).ok());
    ASSERT_TRUE(client->CreateSession("logs", PendulumSession(v1::ALGORITHM_NONE)).ok());
  }

  // Two robots and two loggers, each on its thread with data seeded from `seed`; "arm" takes a
  // robot's steps and a logger's batches at once.
  void StartWorkers(uint64_t seed) {
    StartWorker("arm", "robot-a", /*robot=*/true, seed * 16 + 0);
    StartWorker("cart", "robot-b", /*robot=*/true, seed * 16 + 1);
    StartWorker("arm", "logger-a", /*robot=*/false, seed * 16 + 2);
    StartWorker("logs", "logger-b", /*robot=*/false, seed * 16 + 3);
  }

  // After restart `cycle`: each of `acked` is in `session`'s export once (the missing ones into
  // lost_, any key stored twice into doubled_), and the session answers GetStats, with as many
  // transitions logged at least, and Predict. The number of `acked`.
  uint64_t ExpectTheSessionWhole(const Client& client, const std::string& session,
                                 const std::vector<std::string>& acked, uint64_t cycle) {
    const std::map<std::string, int> counts = ExportCounts(client, session);
    for (const std::string& key : acked) {
      const auto it = counts.find(key);
      const int n = it == counts.end() ? 0 : it->second;
      if (n == 0) lost_.insert(key);
      EXPECT_LE(n, 1) << session << ": an acknowledged transition stored " << n << " times";
    }
    for (const auto& [key, n] : counts) {
      if (n > 1) doubled_.insert(key);
    }
    EXPECT_TRUE(lost_.empty()) << session << ", cycle " << cycle
                               << ": acknowledged transitions lost";
    absl::StatusOr<v1::Stats> stats = client.GetStats(SessionName(session));
    EXPECT_TRUE(stats.ok()) << session << ": " << stats.status();
    if (stats.ok()) {
      EXPECT_GE(stats->logged_transitions(), acked.size()) << session;
    }
    v1::PredictQuery query;
    query.add_state(0.1);
    query.add_state(-0.5);
    query.set_action(1);
    absl::StatusOr<std::vector<v1::Prediction>> predictions =
        client.Predict(SessionName(session), {query});
    EXPECT_TRUE(predictions.ok()) << session << ": " << predictions.status();
    return acked.size();
  }

  // Kill `cycle`: the daemon is killed after a pause drawn from `rng` and started again on the
  // same port; every session is checked. The transitions acknowledged before the kill.
  uint64_t KillRestartAndCheck(std::mt19937_64& rng, uint64_t cycle) {
    std::this_thread::sleep_for(
        std::chrono::milliseconds(std::uniform_int_distribution<int>(50, 900)(rng)));
    const int port = daemon_->port();
    daemon_->Kill();
    // Taken while the daemon is down: every acknowledgement in it came from the killed one.
    std::map<std::string, std::vector<std::string>> acked = Acknowledged();
    Start(port);
    if (HasFatalFailure()) return 0;
    std::unique_ptr<Client> client = Connect();  // a failure when it cannot
    if (client == nullptr) return 0;
    uint64_t acknowledged = 0;
    for (const char* session : {"arm", "cart", "logs"}) {
      acknowledged += ExpectTheSessionWhole(*client, session, acked[session], cycle);
    }
    EXPECT_TRUE(doubled_.empty()) << "cycle " << cycle << ": transitions stored twice";
    return acknowledged;
  }

  // Stops the workers; prints what each had acknowledged and the run's totals.
  void StopWorkersAndReport(uint64_t seed, uint64_t cycles, uint64_t acknowledged,
                            std::chrono::steady_clock::time_point started) {
    StopWorkers();
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    for (const auto& w : workers_) {
      std::cout << "crash_loop: " << w->client_id << " on " << w->session << ": "
                << w->acks.Acknowledged().size() << " transitions acknowledged\n";
    }
    std::cout << "crash_loop: seed " << seed << ", cycles " << cycles << ", acked " << acknowledged
              << ", lost " << lost_.size() << ", doubled " << doubled_.size() << ", wall "
              << seconds << " s\n";
  }

  std::set<std::string> lost_, doubled_;  // over all cycles
};

TEST_F(CrashLoopTest, NoAcknowledgedTransitionIsLostOrDoubledAcrossKills) {
  const uint64_t seed = EnvOr("DYNAMEM_CRASH_SEED", kDefaultSeed);
  const uint64_t cycles = EnvOr("DYNAMEM_CRASH_CYCLES", kDefaultCycles);
  SCOPED_TRACE(absl::StrCat("DYNAMEM_CRASH_SEED=", seed));
  const auto started = std::chrono::steady_clock::now();
  ASSERT_NO_FATAL_FAILURE(CreateSessions());
  StartWorkers(seed);
  std::mt19937_64 rng(seed);
  uint64_t acknowledged = 0, cycle = 0;
  for (; cycle < cycles && !HasFailure(); ++cycle) acknowledged = KillRestartAndCheck(rng, cycle);
  StopWorkersAndReport(seed, cycle, acknowledged, started);
  EXPECT_EQ(cycle, cycles);
}

}  // namespace
}  // namespace dynamem
