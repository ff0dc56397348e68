#include "server/session/session_options.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "core/rl/session_defaults.h"
#include "proto/convert/status_details.h"

namespace dynamem::server {
namespace {

constexpr int kMaxStateDim = 64;
constexpr int kMaxActions = 1024;
constexpr int kMaxActionDim = 64;
constexpr size_t kMaxDimensionNameBytes = 64;
constexpr size_t kMaxNameBytes = 128;
constexpr uint64_t kMaxCapacity = uint64_t{1} << 31;

absl::Status Invalid(absl::string_view field, absl::string_view what) {
  return InvalidField(field, what);
}

absl::Status CheckIn(absl::string_view field, double value, double low, bool low_open, double high,
                     bool high_open) {
  const bool ok = std::isfinite(value) && (low_open ? value > low : value >= low) &&
                  (high_open ? value < high : value <= high);
  if (ok) return absl::OkStatus();
  return Invalid(field, absl::StrCat("must be in ", low_open ? "(" : "[", low, ", ", high,
                                     high_open ? ")" : "]", ", got ", value));
}

absl::StatusOr<StateSpace> MakeStateSpace(const v1::SessionOptions& options) {
  if (options.state_size() == 0) {
    return Invalid("options.state", "must have at least one dimension");
  }
  if (options.state_size() > kMaxStateDim) {
    return Invalid("options.state", absl::StrCat("has ", options.state_size(),
                                                 " dimensions, at most ", kMaxStateDim));
  }
  StateSpace space;
  absl::flat_hash_set<std::string> names;
  for (int d = 0; d < options.state_size(); ++d) {
    const v1::StateDimension& dim = options.state(d);
    const std::string field = absl::StrCat("options.state[", d, "]");
    if (!std::isfinite(dim.lower()) || !std::isfinite(dim.upper()) || !(dim.lower() < dim.upper())) {
      return Invalid(field, absl::StrCat("needs finite lower < upper, got lower ", dim.lower(),
                                         ", upper ", dim.upper()));
    }
    // The tile coding divides by the width: one that overflows would make every tile index NaN.
    if (!std::isfinite(dim.upper() - dim.lower())) {
      return Invalid(field, absl::StrCat("needs a finite width upper - lower, got lower ",
                                         dim.lower(), ", upper ", dim.upper()));
    }
    if (dim.name().size() > kMaxDimensionNameBytes) {
      return Invalid(absl::StrCat(field, ".name"),
                     absl::StrCat("must be at most ", kMaxDimensionNameBytes, " bytes, got ",
                                  dim.name().size()));
    }
    for (const char c : dim.name()) {
      if (c <= ' ' || c > '~') {
        return Invalid(absl::StrCat(field, ".name"), "must be printable ASCII without spaces");
      }
    }
    if (!dim.name().empty() && !names.insert(dim.name()).second) {
      return Invalid(absl::StrCat(field, ".name"), absl::StrCat("'", dim.name(), "' is used twice"));
    }
    space.lower.push_back(dim.lower());
    space.upper.push_back(dim.upper());
    space.periodic.push_back(dim.periodic());
  }
  return space;
}

absl::StatusOr<std::vector<std::vector<double>>> MakeActions(const v1::SessionOptions& options) {
  if (options.actions_size() == 0) return Invalid("options.actions", "must have at least one action");
  if (options.actions_size() > kMaxActions) {
    return Invalid("options.actions", absl::StrCat("has ", options.actions_size(),
                                                   " actions, at most ", kMaxActions));
  }
  std::vector<std::vector<double>> actions;
  const int action_dim = options.actions(0).values_size();
  for (int a = 0; a < options.actions_size(); ++a) {
    const v1::Action& action = options.actions(a);
    const std::string field = absl::StrCat("options.actions[", a, "].values");
    if (action.values_size() == 0 || action.values_size() > kMaxActionDim) {
      return Invalid(field, absl::StrCat("must have 1 to ", kMaxActionDim, " values, got ",
                                         action.values_size()));
    }
    if (action.values_size() != action_dim) {
      return Invalid(field, absl::StrCat("has ", action.values_size(),
                                         " values; options.actions[0] has ", action_dim));
    }
    for (int i = 0; i < action.values_size(); ++i) {
      if (!std::isfinite(action.values(i))) {
        return Invalid(absl::StrCat(field, "[", i, "]"),
                       absl::StrCat("must be finite, got ", action.values(i)));
      }
    }
    actions.emplace_back(action.values().begin(), action.values().end());
  }
  return actions;
}

absl::Status CheckGoal(const v1::Box& goal, int state_dim) {
  if (goal.lower_size() == 0 && goal.upper_size() == 0) return absl::OkStatus();
  if (goal.lower_size() != state_dim || goal.upper_size() != state_dim) {
    return Invalid("options.goal", absl::StrCat("needs ", state_dim, " lower and upper bounds (one per state dimension), got ",
                                               goal.lower_size(), " and ", goal.upper_size()));
  }
  for (int d = 0; d < state_dim; ++d) {
    // Infinite bounds are allowed: a goal that constrains only some dimensions.
    if (std::isnan(goal.lower(d)) || std::isnan(goal.upper(d)) || !(goal.lower(d) < goal.upper(d))) {
      return Invalid(absl::StrCat("options.goal"), absl::StrCat("needs lower[", d, "] < upper[", d, "], got ",
                                               goal.lower(d), " and ", goal.upper(d)));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<LearnedModelOptions> MakeModelOptions(const v1::ModelOptions& m, int state_dim,
                                                     int action_dim) {
  LearnedModelOptions model;
  if (m.has_k()) {
    if (m.k() < 3 || m.k() > 4096) {
      return Invalid("options.model.k", absl::StrCat("must be in [3, 4096], got ", m.k()));
    }
    model.k = static_cast<int>(m.k());
  }
  switch (m.norm()) {
    case v1::NORM_UNSPECIFIED:
    case v1::NORM_L1:
      model.norm = Norm::kL1;
      break;
    case v1::NORM_L2:
      model.norm = Norm::kL2;
      break;
    case v1::NORM_LINF:
      model.norm = Norm::kLinf;
      break;
    default:
      return Invalid("options.model.norm", absl::StrCat("is not a known Norm: ", m.norm()));
  }
  const auto scales = [](absl::string_view field, const auto& values, int dim,
                         std::vector<double>* out) -> absl::Status {
    if (values.empty()) return absl::OkStatus();
    if (values.size() != dim) {
      return Invalid(field, absl::StrCat("needs ", dim, " entries (or none), got ", values.size()));
    }
    for (int i = 0; i < values.size(); ++i) {
      if (!std::isfinite(values[i]) || !(values[i] > 0.0)) {
        return Invalid(absl::StrCat(field, "[", i, "]"),
                       absl::StrCat("must be finite and > 0, got ", values[i]));
      }
    }
    out->assign(values.begin(), values.end());
    return absl::OkStatus();
  };
  if (absl::Status s = scales("options.model.state_scales", m.state_scales(), state_dim,
                              &model.state_scales);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = scales("options.model.action_scales", m.action_scales(), action_dim,
                              &model.action_scales);
      !s.ok()) {
    return s;
  }
  if (m.has_confidence()) {
    if (absl::Status s = CheckIn("options.model.confidence", m.confidence(), 0, true, 1, true);
        !s.ok()) {
      return s;
    }
    model.confidence = m.confidence();
  }
  if (!m.interval_limit().empty()) {
    if (m.interval_limit_size() != state_dim) {
      return Invalid("options.model.interval_limit",
                     absl::StrCat("needs ", state_dim, " entries (one per state dimension) or none, got ",
                                  m.interval_limit_size()));
    }
    for (int i = 0; i < state_dim; ++i) {
      if (std::isnan(m.interval_limit(i)) || m.interval_limit(i) < 0) {
        return Invalid(absl::StrCat("options.model.interval_limit[", i, "]"),
                       absl::StrCat("must be >= 0 (inf allowed), got ", m.interval_limit(i)));
      }
    }
    model.interval_limit.assign(m.interval_limit().begin(), m.interval_limit().end());
  }
  if (m.has_reward_interval_limit()) {
    if (std::isnan(m.reward_interval_limit()) || m.reward_interval_limit() < 0) {
      return Invalid("options.model.reward_interval_limit",
                     absl::StrCat("must be >= 0 (inf allowed), got ", m.reward_interval_limit()));
    }
    model.reward_interval_limit = m.reward_interval_limit();
  }
  model.reject_outliers = m.reject_outliers();
  if (m.has_outlier_threshold()) {
    if (absl::Status s =
            CheckIn("options.model.outlier_threshold", m.outlier_threshold(), 0, true, 8, false);
        !s.ok()) {
      return s;
    }
    model.outlier_threshold = m.outlier_threshold();
  }
  // A memory that holds fewer samples than a fit needs could never answer.
  if (m.capacity() != 0 && (m.capacity() < static_cast<uint64_t>(model.k) ||
                            m.capacity() > kMaxCapacity)) {
    return Invalid("options.model.capacity",
                   absl::StrCat("must be 0 (unbounded) or in [k = ", model.k, ", 2^31], got ",
                                m.capacity()));
  }
  model.capacity = m.capacity();
  return model;
}

absl::StatusOr<AgentKind> MakeKind(v1::Algorithm algorithm) {
  switch (algorithm) {
    case v1::ALGORITHM_SARSA:
      return AgentKind::kSarsa;
    case v1::ALGORITHM_Q_LEARNING:
      return AgentKind::kQLearning;
    case v1::ALGORITHM_DYNA:
      return AgentKind::kDyna;
    case v1::ALGORITHM_PRIORITIZED_SWEEPING:
      return AgentKind::kPs;
    case v1::ALGORITHM_LOOK_AHEAD_DYNA:
      return AgentKind::kLaDyna;
    case v1::ALGORITHM_UNSPECIFIED:
      return Invalid("options.agent.algorithm",
                     "must be set (ALGORITHM_NONE for a model-only session)");
    default:
      return Invalid("options.agent.algorithm", absl::StrCat("is not a known Algorithm: ", algorithm));
  }
}

absl::StatusOr<AgentConfig> MakeAgentConfig(const v1::AgentOptions& a, int state_dim,
                                            int num_actions, const LearnedModelOptions& model) {
  AgentConfig config;
  absl::StatusOr<AgentKind> kind = MakeKind(a.algorithm());
  if (!kind.ok()) return kind.status();
  config.kind = *kind;
  config.model = model;
  switch (a.rule()) {
    case v1::TD_RULE_UNSPECIFIED:
    case v1::TD_RULE_SARSA:
      config.td.rule = TdRule::kSarsa;
      break;
    case v1::TD_RULE_Q_LEARNING:
      config.td.rule = TdRule::kQLearning;
      break;
    default:
      return Invalid("options.agent.rule", absl::StrCat("is not a known TdRule: ", a.rule()));
  }
  if (a.rule() != v1::TD_RULE_UNSPECIFIED &&
      (config.kind == AgentKind::kSarsa || config.kind == AgentKind::kQLearning)) {
    const bool matches = (config.kind == AgentKind::kSarsa) == (a.rule() == v1::TD_RULE_SARSA);
    if (!matches) {
      return Invalid("options.agent.rule", "contradicts options.agent.algorithm (leave it unset)");
    }
  }
  // An empty options.model.interval_limit means no limit, for every algorithm.
  config.limit = IntervalLimit::kNone;
  if (a.has_alpha()) {
    if (absl::Status s = CheckIn("options.agent.alpha", a.alpha(), 0, true, 1, false); !s.ok()) {
      return s;
    }
    config.td.alpha = a.alpha();
  }
  if (a.has_gamma()) {
    if (absl::Status s = CheckIn("options.agent.gamma", a.gamma(), 0, false, 1, false); !s.ok()) {
      return s;
    }
    config.td.gamma = a.gamma();
  }
  // Checked here, so that the message names the API's fields (EpsilonSchedule names its own).
  const v1::Exploration& e = a.exploration();
  if (e.has_initial()) {
    if (absl::Status s = CheckIn("options.agent.exploration.initial", e.initial(), 0, false, 1,
                                 false);
        !s.ok()) {
      return s;
    }
    config.td.epsilon.initial = e.initial();
  }
  if (e.has_decay()) {
    if (absl::Status s = CheckIn("options.agent.exploration.decay", e.decay(), 0, true, 1, false);
        !s.ok()) {
      return s;
    }
    config.td.epsilon.decay = e.decay();
  }
  // An unset minimum never exceeds the initial rate: initial = 0 alone means no exploration.
  config.td.epsilon.minimum =
      e.has_minimum() ? e.minimum() : std::min(config.td.epsilon.minimum, config.td.epsilon.initial);
  if (absl::Status s = CheckIn("options.agent.exploration.minimum", config.td.epsilon.minimum, 0,
                               false, config.td.epsilon.initial, false);
      !s.ok()) {
    return s;
  }
  if (a.planning().has_model_steps()) {
    if (a.planning().model_steps() > 100000) {
      return Invalid("options.agent.planning.model_steps",
                     absl::StrCat("must be at most 100000, got ", a.planning().model_steps()));
    }
    config.td.planning.max_transitions = static_cast<int>(a.planning().model_steps());
  }
  if (a.planning().has_time_us()) {
    if (absl::Status s = CheckIn("options.agent.planning.time_us", a.planning().time_us(), 0, true,
                                 1e9, false);
        !s.ok()) {
      return s;
    }
    config.td.planning.max_seconds = a.planning().time_us() * 1e-6;
    // A time budget alone plans "as long as there is time left".
    if (!a.planning().has_model_steps()) {
      config.td.planning.max_transitions = std::numeric_limits<int>::max();
    }
  }
  // Every field was checked above; this backstop keeps a gap from reaching the agent.
  if (absl::Status s = config.td.Validate(); !s.ok()) {
    return Invalid("options.agent", absl::StrCat("is not accepted: ", s.message()));
  }
  const v1::TileCoding& t = a.tile_coding();
  if (!t.tiles().empty()) {
    if (t.tiles_size() != state_dim) {
      return Invalid("options.agent.tile_coding.tiles",
                     absl::StrCat("needs ", state_dim, " entries (one per state dimension) or none, got ",
                                  t.tiles_size()));
    }
    for (int i = 0; i < t.tiles_size(); ++i) {
      if (t.tiles(i) < 1 || t.tiles(i) > 100000) {
        return Invalid(absl::StrCat("options.agent.tile_coding.tiles[", i, "]"),
                       absl::StrCat("must be in [1, 100000], got ", t.tiles(i)));
      }
      config.q.tiles.push_back(static_cast<int>(t.tiles(i)));
    }
  }
  if (t.has_tilings()) {
    if (t.tilings() < 1 || t.tilings() > 1024) {
      return Invalid("options.agent.tile_coding.tilings",
                     absl::StrCat("must be in [1, 1024], got ", t.tilings()));
    }
    config.q.num_tilings = static_cast<int>(t.tilings());
  }
  switch (t.displacement()) {
    case v1::TILE_DISPLACEMENT_UNSPECIFIED:
    case v1::TILE_DISPLACEMENT_RANDOM:
      config.q.displacement = TileDisplacement::kRandom;
      break;
    case v1::TILE_DISPLACEMENT_UNIFORM:
      config.q.displacement = TileDisplacement::kUniform;
      break;
    default:
      return Invalid("options.agent.tile_coding.displacement",
                     absl::StrCat("is not a known TileDisplacement: ", t.displacement()));
  }
  config.q.hash_size = t.hash_size();
  // Unset tiles are sized to the dimension, hashed when a dense table would outgrow the budget
  // (unless the tilings or the hashing are given): the thesis' 30 x 30 on a 2-D state.
  if (t.tiles().empty()) {
    absl::StatusOr<TileCodedQOptions> sized = DefaultTileCoding(state_dim, num_actions);
    if (!sized.ok()) return Invalid("options.agent.tile_coding", sized.status().message());
    config.q.tiles = sized->tiles;
    if (t.hash_size() == 0 && !t.has_tilings()) config.q.hash_size = sized->hash_size;
  }
  if (t.has_init_low()) config.q.init_low = t.init_low();
  if (t.has_init_high()) config.q.init_high = t.init_high();
  if (!std::isfinite(config.q.init_low) || !std::isfinite(config.q.init_high) ||
      config.q.init_low > config.q.init_high) {
    return Invalid("options.agent.tile_coding",
                   absl::StrCat("needs finite init_low <= init_high, got ", config.q.init_low,
                                " and ", config.q.init_high));
  }
  // The weight table holds its weights for every action, and a checkpoint stores them as one
  // SQLite value, which SQLite caps at 1e9 bytes: beyond 2^26 weights in all (512 MiB) the
  // agent could never be checkpointed, and far beyond the memory its allocation throws (1024
  // actions of 2^28 hashed weights each took the daemon down). Ask for hashing, or a smaller
  // table, instead.
  constexpr int kMaxWeightsLog2 = 26;
  constexpr double kMaxWeights = double{1 << kMaxWeightsLog2};
  if (config.q.hash_size == 0) {
    double weights = config.q.num_tilings;
    for (int d = 0; d < state_dim; ++d) {
      weights *= config.q.tiles[d] + 1;
    }
    if (weights * num_actions > kMaxWeights) {
      return Invalid(
          "options.agent.tile_coding",
          absl::StrCat("needs ", weights, " dense weights per action, ", weights * num_actions,
                       " for the ", num_actions, " actions (more than 2^", kMaxWeightsLog2,
                       "): set hash_size"));
    }
  } else if (static_cast<double>(config.q.hash_size) * num_actions > kMaxWeights) {
    return Invalid("options.agent.tile_coding.hash_size",
                   absl::StrCat("must be at most 2^", kMaxWeightsLog2, " / ", num_actions,
                                " actions = ", (1u << kMaxWeightsLog2) / num_actions, ", got ",
                                config.q.hash_size));
  }
  const v1::PrioritizedSweepingOptions& ps = a.prioritized_sweeping();
  if (ps.has_queue_capacity()) {
    if (ps.queue_capacity() < 1 || ps.queue_capacity() > 10000000) {
      return Invalid("options.agent.prioritized_sweeping.queue_capacity",
                     absl::StrCat("must be in [1, 10000000], got ", ps.queue_capacity()));
    }
    config.ps.queue_capacity = ps.queue_capacity();
  }
  if (ps.has_min_priority()) {
    if (std::isnan(ps.min_priority()) || ps.min_priority() < 0 || std::isinf(ps.min_priority())) {
      return Invalid("options.agent.prioritized_sweeping.min_priority",
                     absl::StrCat("must be finite and >= 0, got ", ps.min_priority()));
    }
    config.ps.min_priority = ps.min_priority();
  }
  const uint64_t seed = a.has_seed() ? a.seed() : 1;
  config.q.seed = seed;  // the value function uses seed and seed + 1
  config.td.seed = seed + 2;
  return config;
}

double WrapInto(double x, double lower, double upper) {
  if (x >= lower && x < upper) return x;
  const double period = upper - lower;
  const double wrapped = x - period * std::floor((x - lower) / period);
  return wrapped < upper ? wrapped : lower;
}

}  // namespace

RemoteTask::RemoteTask(StateSpace space, const std::vector<std::vector<double>>& actions,
                       std::vector<double> goal_lower, std::vector<double> goal_upper)
    : Task(std::move(space), actions, std::numeric_limits<int>::max()),
      goal_lower_(std::move(goal_lower)),
      goal_upper_(std::move(goal_upper)) {}

void RemoteTask::Start(std::mt19937_64& rng, absl::Span<double> state) const {
  for (int d = 0; d < state_dim(); ++d) {
    state[d] = 0.5 * (state_space().lower[d] + state_space().upper[d]);
  }
}

double RemoteTask::Reward(absl::Span<const double> state, int action,
                          absl::Span<const double> next_state) const {
  return 0.0;
}

bool RemoteTask::IsTerminal(absl::Span<const double> state) const {
  if (goal_lower_.empty()) return false;
  const StateSpace& space = state_space();
  for (int d = 0; d < state_dim(); ++d) {
    const double x =
        space.is_periodic(d) ? WrapInto(state[d], space.lower[d], space.upper[d]) : state[d];
    if (!(x > goal_lower_[d] && x < goal_upper_[d])) return false;
  }
  return true;
}

absl::Status CheckName(absl::string_view name, absl::string_view field) {
  if (name.empty() || name.size() > kMaxNameBytes) {
    return Invalid(field, absl::StrCat("must be 1 to ", kMaxNameBytes, " bytes, got ", name.size()));
  }
  for (const char c : name) {
    if (c <= ' ' || c > '~') {
      return Invalid(field, "must be printable ASCII without spaces");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SessionConfig> MakeSessionConfig(const v1::SessionOptions& options) {
  absl::StatusOr<StateSpace> space = MakeStateSpace(options);
  if (!space.ok()) return space.status();
  absl::StatusOr<std::vector<std::vector<double>>> actions = MakeActions(options);
  if (!actions.ok()) return actions.status();
  const int state_dim = space->dim();
  const int action_dim = static_cast<int>((*actions)[0].size());
  if (absl::Status s = CheckGoal(options.goal(), state_dim); !s.ok()) return s;
  absl::StatusOr<LearnedModelOptions> model =
      MakeModelOptions(options.model(), state_dim, action_dim);
  if (!model.ok()) return model.status();

  SessionConfig config;
  config.task = std::make_unique<RemoteTask>(
      *std::move(space), *actions,
      std::vector<double>(options.goal().lower().begin(), options.goal().lower().end()),
      std::vector<double>(options.goal().upper().begin(), options.goal().upper().end()));
  config.model = *std::move(model);
  // The model's own check, against the task (scales, k, capacity).
  if (absl::StatusOr<std::unique_ptr<LearnedModel>> probe =
          LearnedModel::Create(*config.task, config.model);
      !probe.ok()) {
    return Invalid("options.model", absl::StrCat("is not accepted: ", probe.status().message()));
  }
  if (options.agent().algorithm() != v1::ALGORITHM_NONE) {
    absl::StatusOr<AgentConfig> agent = MakeAgentConfig(
        options.agent(), state_dim, static_cast<int>(actions->size()), config.model);
    if (!agent.ok()) return agent.status();
    config.agent = *std::move(agent);
  }
  return config;
}

}  // namespace dynamem::server
