// SARSA, Dyna and prioritized sweeping learn the cart-pole (4-D, trials end in failure) and the
// mountain car (2-D, a sparse goal) through the real dynamemd, driven over the Control stream by
// the client library's ControlLoop, with every option of the session left at its default: the
// session declares only what the robot is (its state dimensions, its actions, the cart-pole's
// safe box or the mountain car's goal box) and its seed. The robot sends the reward; the session
// learns it. Every seeded run reaches its criterion, no update is refused, the session does not
// report divergence, and every Q value an update left (Stats.q_min, q_max) and every Q value Act
// answers over a grid of states lies within the range of possible returns widened by its width
// on each side (tile coding carries an update to neighbouring states). The mean real episodes
// to the criterion of the model-based agents against SARSA's are printed; on the mountain car
// Dyna needs at most half of SARSA's and PS fewer than SARSA's (over 10 seeds PS needs 0.54 x,
// and on the cart-pole neither reaches half: docs/results-learning.md). DYNAMEM_LEARNING_LONG=1
// runs 10 seeds; the default runs 2.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/client.h"
#include "client/lib/control_loop.h"
#include "core/rl/box_task.h"
#include "core/rl/environment.h"
#include "core/sim/cart_pole.h"
#include "core/sim/mountain_car.h"
#include "gtest/gtest.h"
#include "tests/testing/classic_control.h"
#include "tests/testing/dynamemd.h"
#include "tests/testing/robot_options.h"
#include "tests/testing/test_dir.h"

namespace dynamem {
namespace {

using ::dynamem::testing::Dynamemd;
using ::dynamem::testing::RobotOptions;

using System = ::dynamem::testing::ClassicControlSystem;

// One trial of `environment` with the session's agent behind `loop`: its steps and whether it
// ended in a terminal state. The robot says how an episode of `task` ended: in its goal or by
// leaving its safe box.
absl::StatusOr<std::pair<int, bool>> RunTrial(Environment& environment, const BoxTask& task,
                                              ControlLoop& loop, std::mt19937_64& rng) {
  if (absl::Status s = environment.Reset(rng); !s.ok()) return s;
  absl::StatusOr<int> action = loop.Start(environment.state());
  for (int steps = 1;; ++steps) {
    if (!action.ok()) return action.status();
    absl::StatusOr<StepOutcome> outcome = environment.Step(*action);
    if (!outcome.ok()) return outcome.status();
    if (outcome->ended()) {
      const absl::Status s =
          !outcome->terminal ? loop.End(outcome->reward, environment.state(), false)
          : task.InGoal(environment.state())
              ? loop.End(outcome->reward, environment.state(), v1::ENDING_GOAL)
              : loop.End(outcome->reward, environment.state(), v1::ENDING_FAILURE);
      if (!s.ok()) return s;
      return std::make_pair(steps, outcome->terminal);
    }
    action = loop.Step(outcome->reward, environment.state());
  }
}

class ClassicControlDaemonTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<Dynamemd>> daemon = Dynamemd::Start(Dir());
    ASSERT_TRUE(daemon.ok()) << daemon.status();
    daemon_ = *std::move(daemon);
    ClientOptions options;
    options.address = daemon_->address();
    absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
    ASSERT_TRUE(client.ok()) << client.status();
    client_ = *std::move(client);
  }
  void TearDown() override {
    client_.reset();
    if (daemon_ != nullptr) {
      EXPECT_EQ(daemon_->Stop(), 0) << daemon_->log();
    }
    if (!HasFailure()) std::filesystem::remove_all(Dir());
  }
  static std::string Dir() { return ::dynamem::testing::TestDir("classic_control_daemon_test"); }

  // The real episodes of `algorithm` up to and including the first that meets the criterion
  // (-1: none did), checking the session's values on the way out.
  int Learn(const System& system, v1::Algorithm algorithm, int seed) {
    const std::string name = absl::StrCat(v1::Algorithm_Name(algorithm), "-", seed);
    const std::string run = absl::StrCat(system.name, " ", name);
    absl::StatusOr<v1::Session> session =
        client_->CreateSession(name, RobotOptions(*system.task, algorithm, seed));
    EXPECT_TRUE(session.ok()) << run << ": " << session.status();
    if (!session.ok()) return -1;
    const v1::SessionRef ref = SessionName(name);
    ControlLoopOptions loop_options;
    loop_options.client_id = "robot";
    absl::StatusOr<std::unique_ptr<ControlLoop>> loop = client_->OpenControl(ref, loop_options);
    EXPECT_TRUE(loop.ok()) << run << ": " << loop.status();
    if (!loop.ok()) return -1;
    SimulatedEnvironment environment =
        *SimulatedEnvironment::Create(*system.dynamics, *system.task);
    std::mt19937_64 rng(seed);
    int episodes = -1;
    for (int episode = 1; episode <= system.max_episodes; ++episode) {
      absl::StatusOr<std::pair<int, bool>> trial = RunTrial(environment, *system.task, **loop, rng);
      EXPECT_TRUE(trial.ok()) << run << ": " << trial.status();
      if (!trial.ok()) break;
      if (system.criterion(trial->first, trial->second)) {
        episodes = episode;
        break;
      }
    }
    EXPECT_TRUE((*loop)->Close().ok()) << run;
    ExpectValuesInRange(system, ref, run);
    EXPECT_GT(episodes, 0) << run << ": no trial met the criterion";
    return episodes;
  }

  void ExpectValuesInRange(const System& system, const v1::SessionRef& ref,
                           const std::string& run) {
    const double width = system.highest_return - system.lowest_return;
    const double low = system.lowest_return - width, high = system.highest_return + width;
    absl::StatusOr<v1::Stats> stats = client_->GetStats(ref);
    ASSERT_TRUE(stats.ok()) << run << ": " << stats.status();
    EXPECT_EQ(stats->refused_updates(), 0) << run;
    EXPECT_FALSE(stats->diverged()) << run;
    EXPECT_GE(stats->q_min(), low) << run;
    EXPECT_LE(stats->q_max(), high) << run;
    // Act over a grid of 5 points per dimension of the state space.
    const StateSpace& space = system.task->state_space();
    const int dim = space.dim();
    std::vector<double> state(dim);
    int points = 1;
    for (int d = 0; d < dim; ++d) points *= 5;
    for (int i = 0; i < points; ++i) {
      for (int d = 0, rest = i; d < dim; ++d, rest /= 5) {
        state[d] = space.lower[d] + (space.upper[d] - space.lower[d]) * (rest % 5) / 4.0;
      }
      absl::StatusOr<v1::ActResponse> act = client_->Act(ref, state, /*explore=*/false);
      ASSERT_TRUE(act.ok()) << run << ": " << act.status();
      for (double q : act->q_values()) {
        ASSERT_TRUE(std::isfinite(q) && q >= low && q <= high) << run << ": Q " << q;
      }
    }
  }

  // Learns `system` with SARSA, Dyna and PS over the seeds, every run in a thread of its own (a
  // session each, in one daemon); returns each agent's mean real episodes to the criterion
  // (over the runs that met it), in that order.
  std::vector<double> LearnEach(const System& system) {
    const int seeds = ::dynamem::testing::LearningLong() ? 10 : 2;
    const std::vector<v1::Algorithm> algorithms = {v1::ALGORITHM_SARSA, v1::ALGORITHM_DYNA,
                                                   v1::ALGORITHM_PRIORITIZED_SWEEPING};
    std::vector<int> episodes(algorithms.size() * seeds, -1);
    std::vector<std::thread> runs;
    for (size_t a = 0; a < algorithms.size(); ++a) {
      for (int seed = 1; seed <= seeds; ++seed) {
        runs.emplace_back(
            [&, a, seed] { episodes[a * seeds + seed - 1] = Learn(system, algorithms[a], seed); });
      }
    }
    for (std::thread& run : runs) run.join();
    std::printf("%s through dynamemd: real episodes to the criterion\n", system.name.c_str());
    std::vector<double> means;
    for (size_t a = 0; a < algorithms.size(); ++a) {
      std::string line = absl::StrCat("  ", v1::Algorithm_Name(algorithms[a]), ":");
      int total = 0, met = 0;
      for (int s = 0; s < seeds; ++s) {
        const int e = episodes[a * seeds + s];
        absl::StrAppend(&line, " ", e);
        if (e > 0) {
          total += e;
          ++met;
        }
      }
      means.push_back(met > 0 ? static_cast<double>(total) / met : -1.0);
      std::printf("%s  (mean %.1f over %d of %d; %.2f x SARSA's)\n", line.c_str(), means.back(),
                  met, seeds, means.back() / means.front());
    }
    return means;
  }

  std::unique_ptr<Dynamemd> daemon_;
  std::unique_ptr<Client> client_;
};

TEST_F(ClassicControlDaemonTest, CartPole) {
  const CartPoleDynamics dynamics = *CartPoleDynamics::Create();
  const BoxTask task = *MakeCartPoleTask();
  LearnEach(::dynamem::testing::CartPoleSystem(dynamics, task));
}

TEST_F(ClassicControlDaemonTest, MountainCar) {
  const MountainCarDynamics dynamics;
  const BoxTask task = *MakeMountainCarTask();
  const std::vector<double> means =
      LearnEach(::dynamem::testing::MountainCarSystem(dynamics, task));
  EXPECT_LE(means[1], 0.5 * means[0]) << "Dyna against SARSA";
  EXPECT_LT(means[2], means[0]) << "PS against SARSA";
}

}  // namespace
}  // namespace dynamem
