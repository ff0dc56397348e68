// auth_bench: what a bearer token and TLS cost a Control step, measured side by side in one run
// against four real dynamemd daemons (next to this binary) on 127.0.0.1: plaintext without
// tokens (the reference), plaintext with --auth_tokens, TLS with tokens, mutual TLS with
// tokens; certificates from a throw-away CA made with the `openssl` command. Each daemon hosts
// two pendulum sessions driven by the client library's ControlLoop with the options a robot
// gives: SARSA (light learning, so the transport weighs the most) and prioritized sweeping
// (N_m = 3) whose memory Ingest fills to M transitions (the Control step of
// docs/benchmarks.md). The rounds alternate the four daemons so that the machine's load falls
// on all alike. A plain program printing one table.
//
//   auth_bench [--rounds=N] [--episodes=E] [--memory=M]
//
// Each round runs E (default 5) episodes of 100 steps from [pi, 0] per daemon and session, on
// a new stream each, the daemons in turn (each round starting with the next); the table gives
// the median over N (default 30) rounds of the wall time per step and its ratio to the
// plaintext daemon's, and the CPU time per step of the daemon and this client together over
// all rounds (what the cryptography costs, which the scheduling of a loaded machine blurs
// less). M defaults to 50000.
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/client.h"
#include "core/sim/pendulum.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/pendulum_sessions.h"
#include "tests/testing/tls_material.h"

namespace dynamem {
namespace {

using Clock = std::chrono::steady_clock;
constexpr int kEpisodeSteps = 100;
constexpr char kToken[] = "bench-token-0123456789abcdef";

void Check(const absl::Status& status, const char* what) {
  if (!status.ok()) {
    std::fprintf(stderr, "auth_bench: %s: %s\n", what, std::string(status.message()).c_str());
    std::exit(1);
  }
}

struct Setup {
  const char* name = "";
  std::vector<std::string> flags;  // of the daemon, beside --address and --db
  ClientOptions client;            // address filled in at start
  std::unique_ptr<testing::Dynamemd> daemon;
  std::unique_ptr<Client> connection;
  std::vector<double> sarsa_us, ps_us;  // wall time per step, per round
  double cpu_s = 0;                     // of the daemon and the client, every round
};

// CPU seconds of process `pid` so far: the sum over its threads (nanoseconds in schedstat).
double CpuSeconds(pid_t pid) {
  double total = 0;
  for (const auto& task :
       std::filesystem::directory_iterator(absl::StrCat("/proc/", pid, "/task"))) {
    std::ifstream schedstat(task.path() / "schedstat");
    double ns = 0;
    if (schedstat >> ns) total += 1e-9 * ns;
  }
  return total;
}
double OwnCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

// E episodes of 100 steps on a new ControlLoop; the wall time per step in microseconds.
double Round(const Client& client, const std::string& session, const std::string& client_id,
             int episodes) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  ControlLoopOptions options;
  options.client_id = client_id;
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop =
      client.OpenControl(SessionName(session), options);
  Check(loop.status(), "OpenControl");
  const Clock::time_point start = Clock::now();
  for (int e = 0; e < episodes; ++e) {
    double state[2] = {M_PI, 0.0};
    absl::StatusOr<int> action = (*loop)->Start(state);
    for (int t = 0; t < kEpisodeSteps && action.ok(); ++t) {
      const double u[1] = {-3.0 + 3.0 * *action};
      double next[2];
      Check(dynamics.Step(absl::MakeConstSpan(state, 2), u, next), "pendulum");
      const double reward = testing::PendulumReward(next);
      state[0] = next[0];
      state[1] = next[1];
      if (t == kEpisodeSteps - 1) {
        Check((*loop)->End(reward, state, false), "End");
      } else {
        action = (*loop)->Step(reward, state);
      }
    }
    Check(action.status(), "Step");
  }
  Check((*loop)->Close(), "Close");
  return std::chrono::duration<double, std::micro>(Clock::now() - start).count() /
         (episodes * kEpisodeSteps);
}

// Ingests `transitions` into the session "ps" in batches of 500, every one acknowledged.
void Fill(const Client& client, const std::vector<v1::Transition>& transitions) {
  absl::StatusOr<std::unique_ptr<IngestStream>> stream =
      client.OpenIngest(SessionName("ps"), "filler");
  Check(stream.status(), "OpenIngest");
  constexpr size_t kBatch = 500;
  uint64_t sequence = 0;
  for (size_t at = 0; at < transitions.size(); at += kBatch) {
    const size_t n = std::min(kBatch, transitions.size() - at);
    Check((*stream)->Send(++sequence, absl::MakeConstSpan(transitions).subspan(at, n)), "Ingest");
  }
  Check((*stream)->Close(), "Ingest");
}

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

int Main(int argc, char** argv) {
  int rounds = 30;
  int episodes = 5;
  int memory = 50000;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("--rounds=", 0) == 0) {
      rounds = std::max(1, std::atoi(arg.c_str() + 9));
    } else if (arg.rfind("--episodes=", 0) == 0) {
      episodes = std::max(1, std::atoi(arg.c_str() + 11));
    } else if (arg.rfind("--memory=", 0) == 0) {
      memory = std::max(0, std::atoi(arg.c_str() + 9));
    } else {
      std::fprintf(stderr, "usage: auth_bench [--rounds=N] [--episodes=E] [--memory=M]\n");
      return 2;
    }
  }
  const std::string dir =
      absl::StrCat(std::filesystem::temp_directory_path().string(), "/auth_bench_", getpid());
  std::filesystem::create_directories(dir);
  absl::StatusOr<testing::TlsMaterial> tls = testing::MakeTlsMaterial(dir);
  Check(tls.status(), "certificates");
  const std::string tokens = dir + "/tokens";
  std::ofstream(tokens) << kToken << " write\n";

  ClientOptions plain;
  ClientOptions token = plain;
  token.token = kToken;
  ClientOptions over_tls = token;
  over_tls.tls_ca = tls->ca;
  ClientOptions mutual = over_tls;
  mutual.tls_cert = tls->client_cert;
  mutual.tls_key = tls->client_key;
  const std::vector<std::string> auth = {"--auth_tokens", tokens};
  std::vector<std::string> tls_flags = {"--auth_tokens",  tokens,      "--tls_cert",
                                        tls->server_cert, "--tls_key", tls->server_key};
  std::vector<std::string> mtls_flags = tls_flags;
  mtls_flags.insert(mtls_flags.end(), {"--tls_client_ca", tls->ca});

  const std::vector<v1::Transition> fill = testing::PendulumTransitions(memory, 1);
  std::vector<Setup> setups;
  const auto add = [&setups](const char* name, std::vector<std::string> flags,
                             const ClientOptions& client) {
    Setup& s = setups.emplace_back();
    s.name = name;
    s.flags = std::move(flags);
    s.client = client;
  };
  add("plaintext, no token", {}, plain);
  add("plaintext, token", auth, token);
  add("TLS, token", tls_flags, over_tls);
  add("mutual TLS, token", mtls_flags, mutual);
  for (size_t i = 0; i < setups.size(); ++i) {
    Setup& s = setups[i];
    const std::string own = absl::StrCat(dir, "/daemon", i);
    std::filesystem::create_directories(own);
    absl::StatusOr<std::unique_ptr<testing::Dynamemd>> daemon =
        testing::Dynamemd::Start(own, 0, s.flags);
    Check(daemon.status(), "dynamemd");
    s.daemon = *std::move(daemon);
    s.client.address = s.daemon->address();
    absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(s.client);
    Check(client.status(), "Connect");
    s.connection = *std::move(client);
    Check(s.connection->CreateSession("sarsa", testing::PendulumSession(v1::ALGORITHM_SARSA))
              .status(),
          "CreateSession");
    v1::SessionOptions ps = testing::PendulumSession(v1::ALGORITHM_PRIORITIZED_SWEEPING);
    ps.mutable_model()->set_capacity(std::max(memory, 1));
    Check(s.connection->CreateSession("ps", ps).status(), "CreateSession");
    Fill(*s.connection, fill);
    Round(*s.connection, "sarsa", "warm-up", 1);
    Round(*s.connection, "ps", "warm-up", 1);
  }
  // Each round starts with another daemon, so that none is always the one after a pause.
  for (int r = 0; r < rounds; ++r) {
    for (size_t k = 0; k < setups.size(); ++k) {
      Setup& s = setups[(r + k) % setups.size()];
      const std::string id = absl::StrCat("robot-", r);
      const double cpu = CpuSeconds(s.daemon->pid()) + OwnCpuSeconds();
      s.sarsa_us.push_back(Round(*s.connection, "sarsa", id, episodes));
      s.ps_us.push_back(Round(*s.connection, "ps", id, episodes));
      s.cpu_s += CpuSeconds(s.daemon->pid()) + OwnCpuSeconds() - cpu;
    }
  }
  std::printf("Control step, %d rounds x %d episodes x %d steps, median (PS memory %d)\n", rounds,
              episodes, kEpisodeSteps, memory);
  std::printf("%-22s %10s %6s %10s %6s %12s %6s\n", "daemon", "SARSA us", "ratio", "PS us", "ratio",
              "CPU us/step", "ratio");
  const double sarsa = Median(setups[0].sarsa_us);
  const double ps = Median(setups[0].ps_us);
  const double steps = 2.0 * rounds * episodes * kEpisodeSteps;
  const double cpu = 1e6 * setups[0].cpu_s / steps;
  for (const Setup& s : setups) {
    const double own_cpu = 1e6 * s.cpu_s / steps;
    std::printf("%-22s %10.1f %6.2f %10.1f %6.2f %12.1f %6.2f\n", s.name, Median(s.sarsa_us),
                Median(s.sarsa_us) / sarsa, Median(s.ps_us), Median(s.ps_us) / ps, own_cpu,
                own_cpu / cpu);
  }
  for (Setup& s : setups) {
    s.connection.reset();
    s.daemon->Stop();
  }
  std::filesystem::remove_all(dir);
  return 0;
}

}  // namespace
}  // namespace dynamem

int main(int argc, char** argv) { return dynamem::Main(argc, argv); }
