// The run grid of `dynamem lab pendulum`: the configurations (an agent kind, and an interval
// limit for the agents with a learned model), the independent seeded runs of each, run in
// parallel on a pool of threads with a progress bar, and what each run leaves behind (its trial
// records, the final greedy policy and the density of its model-generated states). RunGrid owns
// its threads for the call; the results are plain values.
#ifndef DYNAMEM_CLIENT_LAB_PENDULUM_GRID_H_
#define DYNAMEM_CLIENT_LAB_PENDULUM_GRID_H_

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/rl/agent_factory.h"
#include "core/rl/prioritized_sweeping_agent.h"
#include "core/rl/runner.h"
#include "core/sim/pendulum.h"

namespace dynamem {

struct PendulumConfig {
  AgentKind kind = AgentKind::kSarsa;
  // Meaningful only when has_limit (UsesLearnedModel(kind)).
  IntervalLimit limit = IntervalLimit::kTile;
  bool has_limit = false;

  std::string algo_name() const;   // "dyna"
  std::string limit_name() const;  // "tile", or "" without a limit
  std::string label() const;       // "dyna tile", "sarsa"
};

// The grid of `algos` x `limits` (comma-separated command-line names, in the order given); an
// algorithm without a learned model appears once whatever `limits` says. INVALID_ARGUMENT
// naming --algos or --limits for an unknown, repeated or missing name.
absl::StatusOr<std::vector<PendulumConfig>> ParsePendulumGrid(const std::string& algos,
                                                              const std::string& limits);

// The seed of run `run`: a function of `seed` and `run` only (SplitMix64 of both), so a run's
// result depends neither on --jobs nor on the other configurations, and run r of every
// configuration starts from the same value function.
uint64_t PendulumRunSeed(uint64_t seed, int run);

// A (theta, omega) raster over [-pi, pi) x [-max_velocity, max_velocity], cell centres, theta
// the fast index.
struct StateGrid {
  int theta_cells = 0;
  int omega_cells = 0;
  double max_velocity = kPendulumMaxVelocity;
  // The cell of a state (theta wrapped into [-pi, pi), omega clamped); row-major index.
  int CellOf(double theta, double omega) const;
  double Theta(int cell) const;
  double Omega(int cell) const;
  int size() const { return theta_cells * omega_cells; }
};

struct PendulumGridOptions {
  // Independent runs per configuration. Default 30 (thesis). >= 1.
  int runs = 30;
  // Trials per run. Default 1000 (thesis). >= 1.
  int trials = 1000;
  uint64_t seed = 1;
  // Model transitions per real step of the planning agents (the thesis' N_m). Default 3
  // (thesis); Appendix D's reference policy uses 10. >= 0.
  int planning = 3;
  // The learning rate of every update, real and model (TdAgentOptions::alpha). Default 0.8
  // (thesis). In (0, 1].
  double alpha = 0.8;
  // Every tile weight starts uniformly in [q_init_low, q_init_high]. Defaults 0 and 1 (thesis
  // Section 4-2-3). Finite, q_init_low <= q_init_high.
  double q_init_low = 0.0;
  double q_init_high = 1.0;
  // The ps agents' queue options (PrioritizedSweepingOptions' defaults).
  PrioritizedSweepingOptions ps;
  // Worker threads. >= 1.
  int jobs = 1;
  // Greedy policy raster of run 0 (Appendix D) and density raster of every run (Figs. 4-6,
  // 4-13).
  StateGrid policy_grid{121, 121};
  StateGrid density_grid{60, 60};
  // Where the progress bar goes (stderr); null for none. On a terminal it redraws one line,
  // otherwise it writes a line per tenth of the work.
  std::ostream* progress = nullptr;
  bool progress_is_terminal = false;
};

struct PendulumRun {
  std::vector<TrialRecord> trials;
  // Model updates per density_grid cell (all zero for sarsa and qlearning).
  std::vector<int64_t> density;
};

struct PendulumConfigResult {
  PendulumConfig config;
  std::vector<PendulumRun> runs;  // options.runs entries, in run order
  // The voltage of the greedy action of run 0's final value function per policy_grid cell.
  std::vector<double> policy;
};

// The learning curve of one configuration per trial t, over its runs: the learning time (the
// mean over runs of the cumulative steps of trials 0..t, times Ts, in minutes: runs of different
// lengths share one axis by trial index) and the mean, sd, min and max of the reward, and the
// share of runs that reached the goal.
struct TrialStats {
  double minutes = 0, mean = 0, sd = 0, low = 0, high = 0, goal_share = 0;
};
// Every run must have the same number of trials (>= 1).
std::vector<TrialStats> CurveStats(const std::vector<PendulumRun>& runs, double sample_time);

// The early part of learning that the thesis compares ("the first five minutes"), minutes.
inline constexpr double kEarlyMinutes = 5.0;

// A learning curve in four numbers (learning-speed.md).
struct LearningSpeed {
  bool has_early = false;  // false when even trial 0 ends after kEarlyMinutes
  double early_mean = 0;   // mean reward per trial over the first kEarlyMinutes
  double late_mean = 0;    // mean reward over the last tenth of the trials
  double late_sd = 0;      // mean sd over runs in the last half of the trials
  // The share of the last half's trials that reached the goal, over every run: a policy that
  // stops short of the goal region (PS hovering near upright) shows here, not in the reward.
  double late_goal_share = 0;
};
LearningSpeed SummarizeSpeed(const std::vector<TrialStats>& stats);

// Runs every configuration options.runs times on the default DCSC pendulum task (Section 4-2).
// The first failing run's error is returned.
absl::StatusOr<std::vector<PendulumConfigResult>> RunPendulumGrid(
    const std::vector<PendulumConfig>& configs, const PendulumGridOptions& options);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_LAB_PENDULUM_GRID_H_
