#include "client/cli/train_simulators.h"

#include <cmath>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/rl/remote_task.h"
#include "proto/convert/options.h"

namespace dynamem {
namespace {

constexpr char kPendulumName[] = "pendulum";
constexpr char kTwoLinkName[] = "two-link";

// The options of `task` (with its dimensions' `names` and the goal box `goal`) and the lab's
// `config`, as the server turns them back into core's. The flags' errors name the flag.
absl::StatusOr<v1::SessionOptions> MakeSessionOptions(const Task& task,
                                                      const std::vector<std::string>& names,
                                                      const AgentConfig& config, v1::Box goal) {
  absl::StatusOr<SessionConfig> session =
      MakeSessionConfig(task, names, std::vector<double>(goal.lower().begin(), goal.lower().end()),
                        std::vector<double>(goal.upper().begin(), goal.upper().end()), config);
  if (!session.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("--limit: ", session.status().message()));
  }
  if (config.kind == AgentKind::kDynaExact) {
    return absl::InvalidArgumentError(
        "--algo dyna-exact plans with the simulator itself, which the server does not have; use "
        "sarsa, qlearning, dyna, ps or ladyna");
  }
  if (config.td.planning.max_transitions < 0) {
    return absl::InvalidArgumentError("--planning must be >= 0: the API counts model steps");
  }
  return ToProto(*session);
}

// The box lower < x < upper of a goal |x_d| < radius_d.
v1::Box SymmetricBox(const std::vector<double>& radius) {
  v1::Box box;
  for (double r : radius) {
    box.add_lower(-r);
    box.add_upper(r);
  }
  return box;
}

// RunOne's settings in client/lab/pendulum_grid.cc, for run seed `agent.seed`.
AgentConfig LabAgentConfig(const TrainAgent& agent, IntervalLimit default_limit) {
  AgentConfig config;
  config.kind = agent.kind;
  config.limit = agent.limit.value_or(default_limit);
  config.q.seed = agent.seed;
  config.td.seed = agent.seed + 2;
  config.td.planning.max_transitions = agent.planning;
  return config;
}

}  // namespace

absl::StatusOr<TrainEnv> ParseTrainEnv(absl::string_view name) {
  if (name == kPendulumName) return TrainEnv::kPendulum;
  if (name == kTwoLinkName) return TrainEnv::kTwoLink;
  return absl::InvalidArgumentError(absl::StrCat("must be pendulum or two-link, got '", name, "'"));
}

absl::string_view TrainEnvName(TrainEnv env) {
  return env == TrainEnv::kPendulum ? kPendulumName : kTwoLinkName;
}

AgentConfig PendulumAgentConfig(const TrainAgent& agent) {
  return LabAgentConfig(agent, IntervalLimit::kTile);
}

AgentConfig TwoLinkAgentConfig(const TrainAgent& agent) {
  AgentConfig config = LabAgentConfig(agent, IntervalLimit::kNone);
  config.q.tiles = std::vector<int>(TwoLinkArm::kStateDim, 10);
  return config;
}

absl::StatusOr<v1::SessionOptions> PendulumSessionOptions(const PendulumTask& task,
                                                          const TrainAgent& agent) {
  const PendulumTaskOptions& o = task.options();
  return MakeSessionOptions(task, {"theta", "omega"}, PendulumAgentConfig(agent),
                            SymmetricBox({o.goal_theta, o.goal_omega}));
}

absl::StatusOr<v1::SessionOptions> TwoLinkSessionOptions(const TwoLinkTask& task,
                                                         const TrainAgent& agent) {
  const TwoLinkTaskOptions& o = task.options();
  return MakeSessionOptions(
      task, {"theta1", "theta2", "omega1", "omega2"}, TwoLinkAgentConfig(agent),
      o.goal_is_terminal ? SymmetricBox({o.goal_theta, o.goal_theta, o.goal_omega, o.goal_omega})
                         : v1::Box());
}

TrainSimulator::TrainSimulator(TrainEnv env, std::unique_ptr<Dynamics> dynamics,
                               std::unique_ptr<Task> task)
    : env_(env), dynamics_(std::move(dynamics)), task_(std::move(task)) {}

absl::StatusOr<std::unique_ptr<TrainSimulator>> TrainSimulator::Create(TrainEnv env) {
  std::unique_ptr<Dynamics> dynamics;
  std::unique_ptr<Task> task;
  if (env == TrainEnv::kPendulum) {
    absl::StatusOr<PendulumDynamics> d = PendulumDynamics::Create();
    if (!d.ok()) return d.status();
    absl::StatusOr<PendulumTask> t = PendulumTask::Create();
    if (!t.ok()) return t.status();
    dynamics = std::make_unique<PendulumDynamics>(*std::move(d));
    task = std::make_unique<PendulumTask>(*std::move(t));
  } else {
    absl::StatusOr<TwoLinkDynamics> d = TwoLinkDynamics::Create();
    if (!d.ok()) return d.status();
    absl::StatusOr<TwoLinkTask> t = TwoLinkTask::Create();
    if (!t.ok()) return t.status();
    dynamics = std::make_unique<TwoLinkDynamics>(*std::move(d));
    task = std::make_unique<TwoLinkTask>(*std::move(t));
  }
  std::unique_ptr<TrainSimulator> simulator(
      new TrainSimulator(env, std::move(dynamics), std::move(task)));
  absl::StatusOr<SimulatedEnvironment> environment =
      SimulatedEnvironment::Create(*simulator->dynamics_, *simulator->task_);
  if (!environment.ok()) return environment.status();
  simulator->environment_.emplace(*std::move(environment));
  return simulator;
}

absl::StatusOr<v1::SessionOptions> TrainSimulator::SessionOptions(const TrainAgent& agent) const {
  if (env_ == TrainEnv::kPendulum) {
    return PendulumSessionOptions(static_cast<const PendulumTask&>(*task_), agent);
  }
  return TwoLinkSessionOptions(static_cast<const TwoLinkTask&>(*task_), agent);
}

absl::string_view AlgorithmName(v1::Algorithm algorithm) {
  switch (algorithm) {
    case v1::ALGORITHM_NONE:
      return "none";
    case v1::ALGORITHM_SARSA:
      return "sarsa";
    case v1::ALGORITHM_Q_LEARNING:
      return "qlearning";
    case v1::ALGORITHM_DYNA:
      return "dyna";
    case v1::ALGORITHM_PRIORITIZED_SWEEPING:
      return "ps";
    case v1::ALGORITHM_LOOK_AHEAD_DYNA:
      return "ladyna";
    default:
      return "unspecified";
  }
}

}  // namespace dynamem
