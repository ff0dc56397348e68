// SARSA, Dyna and prioritized sweeping learn the cart-pole (4-D, trials end in failure) and the
// mountain car (2-D, a sparse goal) with the defaults of new sessions (NewSessionAgentConfig,
// the reward learned, the seeds as the API's seed gives them): the runs of a daemon's sessions
// with every field unset, learned in process (the same episodes as
// tests/client/classic_control_daemon_test.cc's). Every seeded run reaches its criterion, no
// update is refused, and every Q value an update leaves lies within the range of possible
// returns widened by its width on each side (tile coding carries an update to neighbouring
// states, which can push their values a little past the range, SARSA's too; a divergence, +1e4
// or infinity, lies far outside). On the mountain car Dyna needs at most half of SARSA's real
// episodes and PS fewer than SARSA's; on the cart-pole neither reaches half
// (docs/results-learning.md), which is printed, not asserted. DYNAMEM_LEARNING_LONG=1 runs
// seeds 1-10 (about a minute); the default is 1-3.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/rl/agent_factory.h"
#include "core/rl/environment.h"
#include "core/rl/runner.h"
#include "core/rl/session_defaults.h"
#include "core/sim/cart_pole.h"
#include "core/sim/mountain_car.h"
#include "gtest/gtest.h"
#include "tests/testing/classic_control.h"

namespace dynamem {
namespace {

using System = testing::ClassicControlSystem;

struct RunResult {
  // Real episodes up to and including the first to meet the criterion; -1: none did.
  int episodes = -1;
  AgentCounters counters;
};

// The configuration of a daemon's session with the API's seed `seed` (value function seed,
// agent seed + 2) and every other field unset (tests/proto/new_session_defaults_test.cc).
AgentConfig ConfigFor(AgentKind kind, const System& system, int seed) {
  AgentConfig config = *NewSessionAgentConfig(kind, *system.task);
  config.q.seed = seed;
  config.td.seed = seed + 2;
  return config;
}

RunResult Run(AgentKind kind, const System& system, int seed) {
  std::unique_ptr<TdAgent> agent =
      *MakeAgent(ConfigFor(kind, system, seed), *system.task, system.dynamics);
  SimulatedEnvironment env = *SimulatedEnvironment::Create(*system.dynamics, *system.task);
  std::mt19937_64 rng(seed);
  RunResult result;
  for (int episode = 1; episode <= system.max_episodes; ++episode) {
    const TrialRecord record = *RunTrial(env, *agent, rng);
    if (system.criterion(record.steps, record.reached_goal)) {
      result.episodes = episode;
      break;
    }
  }
  result.counters = agent->counters();
  return result;
}

// Runs every agent on `system` and returns the mean real episodes to the criterion per agent
// (over the runs that met it), in the order sarsa, dyna, ps.
std::vector<double> LearnEach(const System& system) {
  const int seeds = testing::LearningLong() ? 10 : 3;
  const double width = system.highest_return - system.lowest_return;
  std::printf("%s: real episodes to the criterion, Q range\n", system.name.c_str());
  std::vector<double> means;
  for (AgentKind kind : {AgentKind::kSarsa, AgentKind::kDyna, AgentKind::kPs}) {
    std::string line = absl::StrCat("  ", AgentKindName(kind), ":");
    double q_min = system.highest_return, q_max = system.lowest_return;
    int total = 0, met = 0;
    for (int seed = 1; seed <= seeds; ++seed) {
      const RunResult r = Run(kind, system, seed);
      const std::string run = absl::StrCat(system.name, " ", AgentKindName(kind), " seed ", seed);
      absl::StrAppend(&line, " ", r.episodes);
      if (r.episodes > 0) {
        total += r.episodes;
        ++met;
      }
      q_min = std::min(q_min, r.counters.q_min);
      q_max = std::max(q_max, r.counters.q_max);
      EXPECT_GT(r.episodes, 0) << run << ": no trial met the criterion";
      EXPECT_EQ(r.counters.refused_updates, 0) << run;
      EXPECT_GE(r.counters.q_min, system.lowest_return - width) << run;
      EXPECT_LE(r.counters.q_max, system.highest_return + width) << run;
    }
    means.push_back(met > 0 ? static_cast<double>(total) / met : -1.0);
    std::printf("%s  (mean %.1f over %d of %d)  Q in [%.4g, %.4g]\n", line.c_str(), means.back(),
                met, seeds, q_min, q_max);
  }
  return means;
}

TEST(ClassicControlLearningTest, CartPole) {
  const CartPoleDynamics dynamics = *CartPoleDynamics::Create();
  const BoxTask task = *MakeCartPoleTask();
  LearnEach(testing::CartPoleSystem(dynamics, task));
}

TEST(ClassicControlLearningTest, MountainCar) {
  const MountainCarDynamics dynamics;
  const BoxTask task = *MakeMountainCarTask();
  const std::vector<double> means = LearnEach(testing::MountainCarSystem(dynamics, task));
  EXPECT_LE(means[1], 0.5 * means[0]) << "Dyna against SARSA";
  EXPECT_LT(means[2], means[0]) << "PS against SARSA";
}

}  // namespace
}  // namespace dynamem
