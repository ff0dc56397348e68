// The simulated systems that `dynamem train` (and the robot-loop example) drive through
// dynamemd, and the SessionOptions that describe each one exactly as core sees it: the state
// dimensions (names, bounds, periodic flags) and the actions of core's Task, the goal box of its
// IsTerminal, and the model and agent options of the AgentConfig that `dynamem lab pendulum`
// builds for a run, written by dynamem_wire (core's MakeSessionConfig, then ToProto of
// proto/convert/options.h), whose FromProto the server turns back into the AgentConfig, so its
// agent learns exactly what MakeAgent + RunTrials learn in-process: the same seed gives the
// same learning curve. One function per system; plain values and factories.
//
// Seeds: the API's one AgentOptions.seed s stands for the lab's TileCodedQOptions.seed = s and
// TdAgentOptions.seed = s + 2 (the value function uses s and s + 1). `train --seed S` uses the
// lab's run 0 of --seed S: s = PendulumRunSeed(S, 0), the environment seeded with s.
#ifndef DYNAMEM_CLIENT_CLI_TRAIN_SIMULATORS_H_
#define DYNAMEM_CLIENT_CLI_TRAIN_SIMULATORS_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/rl/agent_factory.h"
#include "core/rl/dynamics.h"
#include "core/rl/environment.h"
#include "core/rl/task.h"
#include "core/sim/pendulum.h"
#include "core/sim/two_link_task.h"
#include "dynamem/v1/dynamem.pb.h"

namespace dynamem {

enum class TrainEnv {
  kPendulum,  // "pendulum": the DCSC pendulum swing-up of thesis Section 4-2 (PendulumTask)
  kTwoLink,   // "two-link": the two-link arm task of Appendix C (TwoLinkTask)
};
// INVALID_ARGUMENT listing the names otherwise.
absl::StatusOr<TrainEnv> ParseTrainEnv(absl::string_view name);
absl::string_view TrainEnvName(TrainEnv env);

// What `train` chooses; everything else is core's default (the thesis' settings).
struct TrainAgent {
  AgentKind kind = AgentKind::kSarsa;
  // The model's interval limit (for sarsa and qlearning it only shapes Predict's verdicts).
  // nullopt: the system's default, tile for the pendulum and none for the two-link arm (the
  // named finite limits are the pendulum's).
  std::optional<IntervalLimit> limit;
  // The session's seed s (see above).
  uint64_t seed = 1;
  // Model transitions per real step, N_m. Default 3 (thesis).
  int planning = 3;
};

// The AgentConfig of `dynamem lab pendulum` for one run of seed `agent.seed` (its RunOne), and
// the two-link arm's: the same with 10 tiles per dimension (30^4 tiles per tiling would need
// about a gigabyte of weights).
AgentConfig PendulumAgentConfig(const TrainAgent& agent);
AgentConfig TwoLinkAgentConfig(const TrainAgent& agent);

// The session options of each system for `agent`. INVALID_ARGUMENT naming the flag for what the
// API cannot express (dyna-exact: the server has no simulator) or the task does not allow (a
// named finite --limit on the two-link arm).
absl::StatusOr<v1::SessionOptions> PendulumSessionOptions(const PendulumTask& task,
                                                          const TrainAgent& agent);
absl::StatusOr<v1::SessionOptions> TwoLinkSessionOptions(const TwoLinkTask& task,
                                                         const TrainAgent& agent);

// A simulated system: its dynamics, its default task and an environment over both, with the
// session options for an agent. Owns all three; the environment holds the current trial, so
// one thread drives a simulator.
class TrainSimulator {
 public:
  static absl::StatusOr<std::unique_ptr<TrainSimulator>> Create(TrainEnv env);

  absl::StatusOr<v1::SessionOptions> SessionOptions(const TrainAgent& agent) const;
  Environment& environment() { return *environment_; }
  const Task& task() const { return *task_; }
  TrainEnv env() const { return env_; }

 private:
  TrainSimulator(TrainEnv env, std::unique_ptr<Dynamics> dynamics, std::unique_ptr<Task> task);

  TrainEnv env_;
  std::unique_ptr<Dynamics> dynamics_;
  std::unique_ptr<Task> task_;
  std::optional<SimulatedEnvironment> environment_;  // borrows *dynamics_ and *task_
};

// The CLI's names of the API's algorithms ("sarsa", ..., "none" for a model-only session).
absl::string_view AlgorithmName(v1::Algorithm algorithm);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_TRAIN_SIMULATORS_H_
