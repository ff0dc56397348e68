// sharding_bench: what the proxy of a sharded fleet (docs/scaling.md) costs, measured beside
// direct connections in one run, on 127.0.0.1: 3 real dynamemd replicas (next to this binary)
// behind the real HAProxy (deploy/haproxy/dynamem-haproxy.py), and a fourth daemon alone. A
// plain program printing two tables.
//
//   sharding_bench [--rounds=N] [--episodes=E] [--seconds=S]
//
// 1. Proxy against direct: a SARSA pendulum session on its owner, driven by the client
//    library's ControlLoop, E (default 5) episodes of 100 steps per round, N (default 10)
//    rounds alternating direct and through the proxy; p50 and p99 of every step's wall time,
//    and their ratio (the goal: under 1.5x at p50). Then Ingest: 40 batches of 500 pendulum
//    transitions, 8 in flight, into a model-only session, alternated likewise; transitions per
//    second.
// 2. Aggregate: 3 robots (threads) for S (default 5) seconds, each driving its own session,
//    through the proxy onto the 3 replicas, beside the same 3 robots on the lone daemon;
//    Control steps per second in total. The machine's cores bound both.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/client.h"
#include "client/lib/control_loop.h"
#include "client/lib/ingest_stream.h"
#include "proto/convert/replica.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/haproxy.h"
#include "tests/testing/pendulum_sessions.h"

namespace dynamem {
namespace {

using Clock = std::chrono::steady_clock;

int IntFlag(int argc, char** argv, const std::string& name, int fallback) {
  const std::string prefix = "--" + name + "=";
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]).rfind(prefix, 0) == 0) return std::atoi(argv[i] + prefix.size());
  }
  return fallback;
}

void Check(const absl::Status& status, const char* what) {
  if (!status.ok()) {
    std::fprintf(stderr, "sharding_bench: %s: %s\n", what, std::string(status.message()).c_str());
    std::exit(1);
  }
}

std::unique_ptr<Client> ConnectTo(const std::string& address) {
  ClientOptions options;
  options.address = address;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  Check(client.status(), "connect");
  return *std::move(client);
}

// A name of `prefix`N that replica `owner` of `count` owns.
std::string NameOwnedBy(const std::string& prefix, uint32_t owner, uint32_t count) {
  for (int i = 0;; ++i) {
    const std::string name = absl::StrCat(prefix, i);
    if (OwnerOf(name, count) == owner) return name;
  }
}

// `episodes` pendulum episodes of 100 steps from [pi, 0] on a new stream, each step's wall time
// (microseconds) appended to `times`; the steps taken.
int Episodes(const Client& client, const std::string& session, int episodes,
             std::vector<double>* times) {
  static std::atomic<int> robots{0};
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
      client.OpenControl(SessionName(session), {absl::StrCat("robot-", ++robots)});
  Check(loop.status(), "OpenControl");
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  int steps = 0;
  for (int e = 0; e < episodes; ++e) {
    double state[2] = {M_PI, 0};
    absl::StatusOr<int> action = (*loop)->Start(state);
    Check(action.status(), "Start");
    for (int t = 1; t < 100; ++t) {
      const double u[1] = {-3.0 + 3.0 * *action};
      double next[2];
      Check(dynamics.Step(state, u, next), "pendulum");
      const auto start = Clock::now();
      action = (*loop)->Step(testing::PendulumReward(next), next);
      if (times != nullptr) {
        times->push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
      }
      Check(action.status(), "Step");
      state[0] = next[0];
      state[1] = next[1];
      ++steps;
    }
    Check((*loop)->End(-1.0, state, false), "End");
  }
  Check((*loop)->Close(), "Close");
  return steps;
}

double Percentile(std::vector<double> values, double p) {
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<size_t>(p * values.size()))];
}

// Transitions per second of 40 batches of 500, 8 in flight, into `session`.
double IngestRate(const Client& client, const std::string& session, uint64_t seed) {
  static std::atomic<int> feeders{0};
  const std::vector<v1::Transition> rows = testing::PendulumTransitions(40 * 500, seed);
  absl::StatusOr<std::unique_ptr<IngestStream>> stream =
      client.OpenIngest(SessionName(session), absl::StrCat("feeder-", ++feeders));
  Check(stream.status(), "OpenIngest");
  const auto start = Clock::now();
  for (uint64_t b = 1; b <= 40; ++b) {
    if (b > 8) Check((*stream)->WaitDurable(b - 8), "WaitDurable");
    Check((*stream)->Send(b, absl::MakeConstSpan(rows).subspan((b - 1) * 500, 500)), "Send");
  }
  Check((*stream)->Close(), "Close");
  return rows.size() / std::chrono::duration<double>(Clock::now() - start).count();
}

// Control steps per second of one robot per session, all at once, for `seconds`.
double Aggregate(const std::vector<const Client*>& clients,
                 const std::vector<std::string>& sessions, int seconds) {
  std::atomic<bool> stop{false};
  std::atomic<long> steps{0};
  std::vector<std::thread> robots;
  const auto start = Clock::now();
  for (size_t i = 0; i < sessions.size(); ++i) {
    robots.emplace_back([&, i] {
      while (!stop.load()) steps += Episodes(*clients[i], sessions[i], 1, nullptr);
    });
  }
  std::this_thread::sleep_for(std::chrono::seconds(seconds));
  stop = true;
  for (std::thread& r : robots) r.join();
  return steps.load() / std::chrono::duration<double>(Clock::now() - start).count();
}

int Main(int argc, char** argv) {
  const int rounds = IntFlag(argc, argv, "rounds", 10);
  const int episodes = IntFlag(argc, argv, "episodes", 5);
  const int seconds = IntFlag(argc, argv, "seconds", 5);
  const std::string dir =
      (std::filesystem::temp_directory_path() / absl::StrCat("sharding_bench_", getpid())).string();
  std::filesystem::create_directories(dir);
  std::vector<std::unique_ptr<testing::Dynamemd>> replicas;
  std::vector<std::string> addresses;
  for (int i = 0; i < 4; ++i) {
    const std::string own = absl::StrCat(dir, "/replica", i);
    std::filesystem::create_directories(own);
    std::vector<std::string> flags = {"--replicas", i < 3 ? "3" : "1", "--replica_index",
                                      i < 3 ? absl::StrCat(i) : "0"};
    absl::StatusOr<std::unique_ptr<testing::Dynamemd>> d = testing::Dynamemd::Start(own, 0, flags);
    Check(d.status(), "dynamemd");
    if (i < 3) addresses.push_back((*d)->address());
    replicas.push_back(*std::move(d));
  }
  testing::Haproxy proxy(dir, testing::FreeLoopbackPort(), DYNAMEM_SOURCE_DIR);
  Check(proxy.Start(addresses), "haproxy");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  std::unique_ptr<Client> through = ConnectTo(proxy.address());
  const std::vector<std::string> names = {NameOwnedBy("bench-", 0, 3), NameOwnedBy("bench-", 1, 3),
                                          NameOwnedBy("bench-", 2, 3)};
  std::vector<std::unique_ptr<Client>> direct;
  for (const std::string& a : addresses) direct.push_back(ConnectTo(a));
  std::unique_ptr<Client> alone = ConnectTo(replicas[3]->address());
  for (const std::string& name : names) {
    Check(through->CreateSession(name, testing::PendulumSession(v1::ALGORITHM_SARSA)).status(),
          "CreateSession");
    Check(alone->CreateSession(name, testing::PendulumSession(v1::ALGORITHM_SARSA)).status(),
          "CreateSession alone");
  }
  const std::string ingest = NameOwnedBy("ingest-", 0, 3);
  Check(through->CreateSession(ingest, testing::PendulumSession(v1::ALGORITHM_NONE)).status(),
        "CreateSession ingest");

  // 1. The same session, direct and through the proxy, alternated.
  Episodes(*direct[0], names[0], 1, nullptr);  // warm-up of both paths
  Episodes(*through, names[0], 1, nullptr);
  std::vector<double> direct_times, proxy_times, direct_ingest, proxy_ingest;
  for (int r = 0; r < rounds; ++r) {
    Episodes(*direct[0], names[0], episodes, &direct_times);
    Episodes(*through, names[0], episodes, &proxy_times);
    if (r < 4) {
      direct_ingest.push_back(IngestRate(*direct[0], ingest, 2 * r));
      proxy_ingest.push_back(IngestRate(*through, ingest, 2 * r + 1));
    }
  }
  const double d50 = Percentile(direct_times, 0.5), p50 = Percentile(proxy_times, 0.5);
  const double d99 = Percentile(direct_times, 0.99), p99 = Percentile(proxy_times, 0.99);
  const double di = Percentile(direct_ingest, 0.5), pi = Percentile(proxy_ingest, 0.5);
  std::printf("1. Control step (%zu steps each) and Ingest (median of %zu runs), %d cores\n",
              direct_times.size(), direct_ingest.size(), std::thread::hardware_concurrency());
  std::printf("%-28s %12s %12s %8s\n", "", "direct", "proxy", "ratio");
  std::printf("%-28s %12.1f %12.1f %7.2fx\n", "Control p50 (us)", d50, p50, p50 / d50);
  std::printf("%-28s %12.1f %12.1f %7.2fx\n", "Control p99 (us)", d99, p99, p99 / d99);
  std::printf("%-28s %12.0f %12.0f %7.2fx\n", "Ingest (transitions/s)", di, pi, pi / di);

  // 2. Three robots: one session on each replica through the proxy, beside three sessions on
  // the lone daemon.
  const double sharded = Aggregate({through.get(), through.get(), through.get()}, names, seconds);
  const double single = Aggregate({alone.get(), alone.get(), alone.get()}, names, seconds);
  std::printf("\n2. 3 robots for %d s, Control steps/s in total\n", seconds);
  std::printf("%-28s %12.0f\n%-28s %12.0f\n%-28s %11.2fx\n", "3 replicas, through proxy", sharded,
              "1 daemon, direct", single, "ratio", sharded / single);
  replicas.clear();
  std::filesystem::remove_all(dir);
  return 0;
}

}  // namespace
}  // namespace dynamem

int main(int argc, char** argv) { return dynamem::Main(argc, argv); }
