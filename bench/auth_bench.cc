// auth_bench: what a bearer token and TLS cost a Control step, measured side by side in one run
// against four real dynamemd daemons (next to this binary) on 127.0.0.1: plaintext without
// tokens (the reference), plaintext with --auth_tokens, TLS with tokens, mutual TLS with
// tokens; certificates from a throw-away CA made with the `openssl` command. Each daemon hosts
// a SARSA pendulum session (light learning, so the transport weighs the most) driven by the
// client library's ControlLoop with the options a robot gives; the rounds alternate the four
// so that the machine's load falls on all alike. A plain program printing one table.
//
//   auth_bench [--rounds=N] [--episodes=E]
//
// Each round runs E (default 5) episodes of 100 steps from [pi, 0] per daemon, on a new
// stream each, the daemons in turn (each round starting with the next); the table gives the
// median over N (default 30) rounds of the wall time per step, and the median of each round's
// ratio to the plaintext step.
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
#include "tests/testing/tls_files.h"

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
  const char* name;
  std::vector<std::string> flags;  // of the daemon, beside --address and --db
  ClientOptions client;            // address filled in at start
  std::unique_ptr<testing::Dynamemd> daemon;
  std::unique_ptr<Client> connection;
  std::vector<double> step_us;  // per round
};

// E episodes of 100 steps on a new ControlLoop; the wall time per step in microseconds.
double Round(const Client& client, const std::string& client_id, int episodes) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create({});
  ControlLoopOptions options;
  options.client_id = client_id;
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop = client.OpenControl(SessionName("p"), options);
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

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

int Main(int argc, char** argv) {
  int rounds = 30;
  int episodes = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("--rounds=", 0) == 0) {
      rounds = std::max(1, std::atoi(arg.c_str() + 9));
    } else if (arg.rfind("--episodes=", 0) == 0) {
      episodes = std::max(1, std::atoi(arg.c_str() + 11));
    } else {
      std::fprintf(stderr, "usage: auth_bench [--rounds=N] [--episodes=E]\n");
      return 2;
    }
  }
  const std::string dir =
      absl::StrCat(std::filesystem::temp_directory_path().string(), "/auth_bench_", getpid());
  std::filesystem::create_directories(dir);
  absl::StatusOr<testing::TlsFiles> tls = testing::MakeTlsFiles(dir);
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

  std::vector<Setup> setups;
  setups.push_back({"plaintext, no token", {}, plain, nullptr, nullptr, {}});
  setups.push_back({"plaintext, token", auth, token, nullptr, nullptr, {}});
  setups.push_back({"TLS, token", tls_flags, over_tls, nullptr, nullptr, {}});
  setups.push_back({"mutual TLS, token", mtls_flags, mutual, nullptr, nullptr, {}});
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
    Check(s.connection->CreateSession("p", testing::PendulumSession(v1::ALGORITHM_SARSA)).status(),
          "CreateSession");
    Round(*s.connection, "warm-up", 1);
  }
  // Each round starts with another daemon, so that none is always the one after a pause.
  for (int r = 0; r < rounds; ++r) {
    for (size_t k = 0; k < setups.size(); ++k) {
      Setup& s = setups[(r + k) % setups.size()];
      s.step_us.push_back(Round(*s.connection, absl::StrCat("robot-", r), episodes));
    }
  }
  std::printf("Control step (SARSA pendulum, %d rounds x %d episodes x %d steps, median)\n", rounds,
              episodes, kEpisodeSteps);
  std::printf("%-22s %10s %8s\n", "daemon", "us/step", "ratio");
  for (const Setup& s : setups) {
    // The ratio is the median of the rounds' own ratios: a round's load falls on both.
    std::vector<double> ratios;
    for (int r = 0; r < rounds; ++r) ratios.push_back(s.step_us[r] / setups[0].step_us[r]);
    std::printf("%-22s %10.1f %8.2f\n", s.name, Median(s.step_us), Median(ratios));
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
