#include "client/cli/env_sessions.h"

#include <cmath>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace dynamem {
namespace {

constexpr char kPendulumName[] = "pendulum";
constexpr char kTwoLinkName[] = "two-link";

absl::StatusOr<v1::Algorithm> ToAlgorithm(AgentKind kind) {
  switch (kind) {
    case AgentKind::kSarsa:
      return v1::ALGORITHM_SARSA;
    case AgentKind::kQLearning:
      return v1::ALGORITHM_Q_LEARNING;
    case AgentKind::kDyna:
      return v1::ALGORITHM_DYNA;
    case AgentKind::kPs:
      return v1::ALGORITHM_PRIORITIZED_SWEEPING;
    case AgentKind::kLaDyna:
      return v1::ALGORITHM_LOOK_AHEAD_DYNA;
    case AgentKind::kDynaExact:
      break;
  }
  return absl::InvalidArgumentError(
      "--algo dyna-exact plans with the simulator itself, which the server does not have; use "
      "sarsa, qlearning, dyna, ps or ladyna");
}

v1::Norm ToNorm(Norm norm) {
  switch (norm) {
    case Norm::kL1:
      return v1::NORM_L1;
    case Norm::kL2:
      return v1::NORM_L2;
    case Norm::kLinf:
      return v1::NORM_LINF;
  }
  return v1::NORM_UNSPECIFIED;
}

// The state dimensions, actions and goal box of `task`, and the model and agent of `config`:
// the inverse of the server's translation into core's Task and AgentConfig.
absl::StatusOr<v1::SessionOptions> MakeSessionOptions(const Task& task,
                                                      const std::vector<std::string>& names,
                                                      const AgentConfig& config, v1::Box goal) {
  v1::SessionOptions options;
  const StateSpace& space = task.state_space();
  for (int d = 0; d < space.dim(); ++d) {
    v1::StateDimension* dim = options.add_state();
    dim->set_name(names[d]);
    dim->set_lower(space.lower[d]);
    dim->set_upper(space.upper[d]);
    dim->set_periodic(space.is_periodic(d));
  }
  for (int a = 0; a < task.num_actions(); ++a) {
    const absl::Span<const double> values = task.action(a);
    options.add_actions()->mutable_values()->Add(values.begin(), values.end());
  }
  *options.mutable_goal() = std::move(goal);

  const LearnedModelOptions& model = config.model;
  if (model.known_reward) {
    return absl::InvalidArgumentError(
        "the API has no known-reward model: the server's model predicts the reward");
  }
  v1::ModelOptions* m = options.mutable_model();
  m->set_k(model.k);
  m->set_norm(ToNorm(model.norm));
  m->mutable_state_scales()->Add(model.state_scales.begin(), model.state_scales.end());
  m->mutable_action_scales()->Add(model.action_scales.begin(), model.action_scales.end());
  m->set_confidence(model.confidence);
  absl::StatusOr<std::vector<double>> limit = IntervalLimitValues(config.limit, space.dim());
  if (!limit.ok())
    return absl::InvalidArgumentError(absl::StrCat("--limit: ", limit.status().message()));
  m->mutable_interval_limit()->Add(limit->begin(), limit->end());
  m->set_reward_interval_limit(model.reward_interval_limit);
  m->set_reject_outliers(false);  // core's LearnedModel has no outlier rejection
  m->set_capacity(model.capacity);

  absl::StatusOr<v1::Algorithm> algorithm = ToAlgorithm(config.kind);
  if (!algorithm.ok()) return algorithm.status();
  v1::AgentOptions* agent = options.mutable_agent();
  agent->set_algorithm(*algorithm);
  // MakeAgent sets the rule of sarsa and qlearning from the kind; the others use td.rule.
  const TdRule rule = config.kind == AgentKind::kSarsa       ? TdRule::kSarsa
                      : config.kind == AgentKind::kQLearning ? TdRule::kQLearning
                                                             : config.td.rule;
  agent->set_rule(rule == TdRule::kSarsa ? v1::TD_RULE_SARSA : v1::TD_RULE_Q_LEARNING);
  agent->set_alpha(config.td.alpha);
  agent->set_gamma(config.td.gamma);
  agent->mutable_exploration()->set_initial(config.td.epsilon.initial);
  agent->mutable_exploration()->set_decay(config.td.epsilon.decay);
  agent->mutable_exploration()->set_minimum(config.td.epsilon.minimum);

  const TileCodedQOptions& q = config.q;
  v1::TileCoding* tiles = agent->mutable_tile_coding();
  // MakeTileCodedQ's default, written out.
  const std::vector<int> per_dim = q.tiles.empty() ? std::vector<int>(space.dim(), 30) : q.tiles;
  tiles->mutable_tiles()->Add(per_dim.begin(), per_dim.end());
  tiles->set_tilings(q.num_tilings);
  tiles->set_displacement(q.displacement == TileDisplacement::kRandom
                              ? v1::TILE_DISPLACEMENT_RANDOM
                              : v1::TILE_DISPLACEMENT_UNIFORM);
  tiles->set_hash_size(q.hash_size);
  tiles->set_init_low(q.init_low);
  tiles->set_init_high(q.init_high);

  const PlanningBudgetOptions& planning = config.td.planning;
  if (planning.max_transitions < 0) {
    return absl::InvalidArgumentError("--planning must be >= 0: the API counts model steps");
  }
  agent->mutable_planning()->set_model_steps(planning.max_transitions);
  if (std::isfinite(planning.max_seconds)) {
    agent->mutable_planning()->set_time_us(planning.max_seconds * 1e6);
  }
  agent->mutable_prioritized_sweeping()->set_queue_capacity(config.ps.queue_capacity);
  agent->mutable_prioritized_sweeping()->set_min_priority(config.ps.min_priority);

  if (config.td.seed != q.seed + 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("the API's one seed s means value-function seed s and agent seed s + 2; got ",
                     q.seed, " and ", config.td.seed));
  }
  agent->set_seed(q.seed);
  return options;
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
