// The episode loop: runs trials of an Agent on an Environment and records, per trial, what the
// thesis' learning curves and Tables 4-2 and 4-3 are made of. Deterministic for a seed (every
// field except the wall times). Borrows the environment and the agent for the call; not
// thread-safe per pair, independent pairs may run in parallel.
#ifndef DYNAMEM_CORE_RL_RUNNER_H_
#define DYNAMEM_CORE_RL_RUNNER_H_

#include <cstdint>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/rl/agent.h"
#include "core/rl/environment.h"

namespace dynamem {

struct TrialRecord {
  double reward = 0.0;  // sum of the rewards of the trial
  int steps = 0;        // real time steps
  // Counter increments during the trial (see AgentCounters).
  int64_t real_updates = 0;
  int64_t model_updates = 0;
  int64_t model_discarded = 0;
  bool reached_goal = false;
  // Wall time of the agent's computation per real step (its Start is counted with the first
  // step), microseconds; the environment's simulation is not included.
  double mean_step_us = 0.0;
  double max_step_us = 0.0;
};

struct RunOptions {
  // Trials to run. Default 1000 (thesis). >= 1.
  int num_trials = 1000;
  // Seed of the environment's start states (unused by tasks with a fixed start).
  uint64_t seed = 1;

  // Checks every field; the message names the field and the allowed range.
  absl::Status Validate() const;
};

// One trial: Reset, then Start / Step ... / End until the goal or the step limit.
absl::StatusOr<TrialRecord> RunTrial(Environment& environment, Agent& agent, std::mt19937_64& rng);

// options.num_trials trials in a row, the agent learning throughout.
absl::StatusOr<std::vector<TrialRecord>> RunTrials(Environment& environment, Agent& agent,
                                                   const RunOptions& options);

// When the goal was first reached: the 0-based trial and the real steps taken up to and
// including that trial (times Ts: the learning time of the thesis' "about 3 minutes").
struct FirstGoal {
  int trial = -1;  // -1: never
  int64_t steps = 0;
};
FirstGoal FindFirstGoal(absl::Span<const TrialRecord> records);

}  // namespace dynamem

#endif  // DYNAMEM_CORE_RL_RUNNER_H_
