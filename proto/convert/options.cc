#include "proto/convert/options.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "core/rl/session_defaults.h"
#include "proto/convert/status_details.h"

namespace dynamem {
namespace {

constexpr int kMaxStateDim = 64;
constexpr int kMaxActions = 1024;
constexpr int kMaxActionDim = 64;
constexpr size_t kMaxDimensionNameBytes = 64;
constexpr size_t kMaxNameBytes = 128;
constexpr uint64_t kMaxCapacity = uint64_t{1} << 31;
constexpr int kMaxGoals = 64;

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

// The state space and the dimensions' names.
absl::StatusOr<StateSpace> MakeStateSpace(const v1::SessionOptions& options,
                                          std::vector<std::string>* names_out) {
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
    if (!std::isfinite(dim.lower()) || !std::isfinite(dim.upper()) ||
        !(dim.lower() < dim.upper())) {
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
      return Invalid(absl::StrCat(field, ".name"),
                     absl::StrCat("'", dim.name(), "' is used twice"));
    }
    space.lower.push_back(dim.lower());
    space.upper.push_back(dim.upper());
    space.periodic.push_back(dim.periodic());
    names_out->push_back(dim.name());
  }
  return space;
}

absl::StatusOr<std::vector<std::vector<double>>> MakeActions(const v1::SessionOptions& options) {
  if (options.actions_size() == 0)
    return Invalid("options.actions", "must have at least one action");
  if (options.actions_size() > kMaxActions) {
    return Invalid("options.actions",
                   absl::StrCat("has ", options.actions_size(), " actions, at most ", kMaxActions));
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
    return Invalid(
        "options.goal",
        absl::StrCat("needs ", state_dim, " lower and upper bounds (one per state dimension), got ",
                     goal.lower_size(), " and ", goal.upper_size()));
  }
  for (int d = 0; d < state_dim; ++d) {
    // Infinite bounds are allowed: a goal that constrains only some dimensions.
    if (std::isnan(goal.lower(d)) || std::isnan(goal.upper(d)) ||
        !(goal.lower(d) < goal.upper(d))) {
      return Invalid(absl::StrCat("options.goal"),
                     absl::StrCat("needs lower[", d, "] < upper[", d, "], got ", goal.lower(d),
                                  " and ", goal.upper(d)));
    }
  }
  return absl::OkStatus();
}

// The closed box `box` of `field`: one bound per state dimension on each side, infinite allowed,
// NaN not, lower <= upper, and a finite state able to lie in it (lower < +inf, upper > -inf).
absl::StatusOr<StateBox> MakeClosedBox(const v1::Box& box, int state_dim, absl::string_view field) {
  StateBox out;
  if (box.lower_size() != state_dim || box.upper_size() != state_dim) {
    return Invalid(field, absl::StrCat("needs ", state_dim,
                                       " lower and upper bounds (one per state dimension), got ",
                                       box.lower_size(), " and ", box.upper_size()));
  }
  for (int d = 0; d < state_dim; ++d) {
    if (std::isnan(box.lower(d)) || std::isnan(box.upper(d)) || !(box.lower(d) <= box.upper(d))) {
      return Invalid(field,
                     absl::StrCat("needs lower[", d, "] <= upper[", d, "] (inf allowed), got ",
                                  box.lower(d), " and ", box.upper(d)));
    }
    constexpr double kInf = std::numeric_limits<double>::infinity();
    if (box.lower(d) == kInf || box.upper(d) == -kInf) {
      return Invalid(field,
                     absl::StrCat("holds no state: lower[", d, "] ", box.lower(d), " and upper[", d,
                                  "] ", box.upper(d), " leave no finite value between them"));
    }
  }
  out.lower.assign(box.lower().begin(), box.lower().end());
  out.upper.assign(box.upper().begin(), box.upper().end());
  return out;
}

// options.goals and options.safe into `task`.
absl::Status MakeBoxes(const v1::SessionOptions& options, int state_dim, RemoteTaskOptions* task) {
  if (options.goals_size() > kMaxGoals) {
    return Invalid("options.goals",
                   absl::StrCat("has ", options.goals_size(), " boxes, at most ", kMaxGoals));
  }
  for (int g = 0; g < options.goals_size(); ++g) {
    absl::StatusOr<StateBox> box =
        MakeClosedBox(options.goals(g), state_dim, absl::StrCat("options.goals[", g, "]"));
    if (!box.ok()) return box.status();
    task->goals.push_back(*std::move(box));
  }
  if (options.safe().lower_size() == 0 && options.safe().upper_size() == 0) {
    return absl::OkStatus();
  }
  absl::StatusOr<StateBox> safe = MakeClosedBox(options.safe(), state_dim, "options.safe");
  if (!safe.ok()) return safe.status();
  task->safe = *std::move(safe);
  return absl::OkStatus();
}

absl::Status MakeWeights(const google::protobuf::RepeatedField<double>& values, int dim,
                         absl::string_view field, std::vector<double>* out) {
  if (values.size() != dim) {
    return Invalid(field, absl::StrCat("needs ", dim, " entries, got ", values.size()));
  }
  for (int i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i]) || values[i] < 0) {
      return Invalid(absl::StrCat(field, "[", i, "]"),
                     absl::StrCat("must be finite and >= 0, got ", values[i]));
    }
  }
  out->assign(values.begin(), values.end());
  return absl::OkStatus();
}

// options.reward: learned when unset.
absl::StatusOr<KnownReward> MakeReward(const v1::SessionOptions& options, int state_dim,
                                       int action_dim) {
  KnownReward reward;
  if (!options.has_reward()) return reward;
  const v1::DeclaredReward& r = options.reward();
  switch (r.form_case()) {
    case v1::DeclaredReward::kConstant:
      reward.kind = RewardKind::kConstant;
      if (!std::isfinite(r.constant().step())) {
        return Invalid("options.reward.constant.step",
                       absl::StrCat("must be finite, got ", r.constant().step()));
      }
      reward.step = r.constant().step();
      break;
    case v1::DeclaredReward::kQuadratic:
      reward.kind = RewardKind::kQuadratic;
      if (absl::Status s =
              MakeWeights(r.quadratic().state_weights(), state_dim,
                          "options.reward.quadratic.state_weights", &reward.state_weights);
          !s.ok()) {
        return s;
      }
      if (absl::Status s =
              MakeWeights(r.quadratic().action_weights(), action_dim,
                          "options.reward.quadratic.action_weights", &reward.action_weights);
          !s.ok()) {
        return s;
      }
      break;
    case v1::DeclaredReward::FORM_NOT_SET:
      return Invalid("options.reward", "needs constant or quadratic (or leave it unset)");
  }
  if (r.has_goal_reward()) {
    if (!std::isfinite(r.goal_reward())) {
      return Invalid("options.reward.goal_reward",
                     absl::StrCat("must be finite, got ", r.goal_reward()));
    }
    reward.goal = r.goal_reward();
  }
  if (r.has_failure_reward()) {
    if (!std::isfinite(r.failure_reward())) {
      return Invalid("options.reward.failure_reward",
                     absl::StrCat("must be finite, got ", r.failure_reward()));
    }
    reward.failure = r.failure_reward();
  }
  return reward;
}

// Scale factors, one per dimension, or none (unscaled).
absl::Status MakeScales(absl::string_view field,
                        const google::protobuf::RepeatedField<double>& values, int dim,
                        std::vector<double>* out) {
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
}

// The interval limits of the state dimensions and of the reward.
absl::Status MakeIntervalLimits(const v1::ModelOptions& m, int state_dim,
                                LearnedModelOptions* model) {
  if (!m.interval_limit().empty()) {
    if (m.interval_limit_size() != state_dim) {
      return Invalid(
          "options.model.interval_limit",
          absl::StrCat("needs ", state_dim, " entries (one per state dimension) or none, got ",
                       m.interval_limit_size()));
    }
    for (int i = 0; i < state_dim; ++i) {
      if (std::isnan(m.interval_limit(i)) || m.interval_limit(i) < 0) {
        return Invalid(absl::StrCat("options.model.interval_limit[", i, "]"),
                       absl::StrCat("must be >= 0 (inf allowed), got ", m.interval_limit(i)));
      }
    }
    model->interval_limit.assign(m.interval_limit().begin(), m.interval_limit().end());
  }
  if (m.has_reward_interval_limit()) {
    if (std::isnan(m.reward_interval_limit()) || m.reward_interval_limit() < 0) {
      return Invalid("options.model.reward_interval_limit",
                     absl::StrCat("must be >= 0 (inf allowed), got ", m.reward_interval_limit()));
    }
    model->reward_interval_limit = m.reward_interval_limit();
  }
  if (m.has_termination_interval_limit()) {
    if (std::isnan(m.termination_interval_limit()) || m.termination_interval_limit() < 0) {
      return Invalid(
          "options.model.termination_interval_limit",
          absl::StrCat("must be >= 0 (inf allowed), got ", m.termination_interval_limit()));
    }
    model->termination_interval_limit = m.termination_interval_limit();
  }
  return absl::OkStatus();
}

absl::StatusOr<LearnedModelOptions> MakeModelOptions(const v1::ModelOptions& m, int state_dim,
                                                     int action_dim) {
  LearnedModelOptions model;
  model.k = DefaultK(state_dim, action_dim);
  model.learn_termination = !m.has_learn_termination() || m.learn_termination();
  model.clamp_reward = !m.has_clamp_reward() || m.clamp_reward();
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
  if (absl::Status s = MakeScales("options.model.state_scales", m.state_scales(), state_dim,
                                  &model.state_scales);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = MakeScales("options.model.action_scales", m.action_scales(), action_dim,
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
  if (absl::Status s = MakeIntervalLimits(m, state_dim, &model); !s.ok()) return s;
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
  if (m.capacity() != 0 &&
      (m.capacity() < static_cast<uint64_t>(model.k) || m.capacity() > kMaxCapacity)) {
    return Invalid(
        "options.model.capacity",
        absl::StrCat("must be 0 (unbounded) or in [k = ", model.k, ", 2^31], got ", m.capacity()));
  }
  if (m.unbounded_capacity() && m.capacity() != 0) {
    return Invalid("options.model.capacity",
                   absl::StrCat("must be 0 with unbounded_capacity, got ", m.capacity()));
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
      return Invalid("options.agent.algorithm",
                     absl::StrCat("is not a known Algorithm: ", algorithm));
  }
}

// The learning rule (sarsa and qlearning imply theirs: a rule given must agree).
absl::Status MakeRule(const v1::AgentOptions& a, AgentKind kind, TdAgentOptions* td) {
  switch (a.rule()) {
    case v1::TD_RULE_UNSPECIFIED:
    case v1::TD_RULE_SARSA:
      td->rule = TdRule::kSarsa;
      break;
    case v1::TD_RULE_Q_LEARNING:
      td->rule = TdRule::kQLearning;
      break;
    default:
      return Invalid("options.agent.rule", absl::StrCat("is not a known TdRule: ", a.rule()));
  }
  if (a.rule() != v1::TD_RULE_UNSPECIFIED &&
      (kind == AgentKind::kSarsa || kind == AgentKind::kQLearning)) {
    const bool matches = (kind == AgentKind::kSarsa) == (a.rule() == v1::TD_RULE_SARSA);
    if (!matches) {
      return Invalid("options.agent.rule", "contradicts options.agent.algorithm (leave it unset)");
    }
  }
  // The rule that MakeAgent gives sarsa and qlearning, so that ToProto writes it out.
  if (kind == AgentKind::kSarsa) td->rule = TdRule::kSarsa;
  if (kind == AgentKind::kQLearning) td->rule = TdRule::kQLearning;
  return absl::OkStatus();
}

// alpha, gamma, the exploration schedule and the planning budget.
absl::Status MakeTdOptions(const v1::AgentOptions& a, AgentKind kind, TdAgentOptions* td) {
  if (UsesLearnedModel(kind)) td->alpha = kModelBasedAlpha;
  if (a.has_alpha()) {
    if (absl::Status s = CheckIn("options.agent.alpha", a.alpha(), 0, true, 1, false); !s.ok()) {
      return s;
    }
    td->alpha = a.alpha();
  }
  if (a.has_gamma()) {
    if (absl::Status s = CheckIn("options.agent.gamma", a.gamma(), 0, false, 1, false); !s.ok()) {
      return s;
    }
    td->gamma = a.gamma();
  }
  // Checked here, so that the message names the API's fields (EpsilonSchedule names its own).
  const v1::Exploration& e = a.exploration();
  if (e.has_initial()) {
    if (absl::Status s =
            CheckIn("options.agent.exploration.initial", e.initial(), 0, false, 1, false);
        !s.ok()) {
      return s;
    }
    td->epsilon.initial = e.initial();
  }
  if (e.has_decay()) {
    if (absl::Status s = CheckIn("options.agent.exploration.decay", e.decay(), 0, true, 1, false);
        !s.ok()) {
      return s;
    }
    td->epsilon.decay = e.decay();
  }
  // An unset minimum never exceeds the initial rate: initial = 0 alone means no exploration.
  td->epsilon.minimum =
      e.has_minimum() ? e.minimum() : std::min(td->epsilon.minimum, td->epsilon.initial);
  if (absl::Status s = CheckIn("options.agent.exploration.minimum", td->epsilon.minimum, 0, false,
                               td->epsilon.initial, false);
      !s.ok()) {
    return s;
  }
  if (a.planning().has_model_steps()) {
    if (a.planning().model_steps() > 100000) {
      return Invalid("options.agent.planning.model_steps",
                     absl::StrCat("must be at most 100000, got ", a.planning().model_steps()));
    }
    td->planning.max_transitions = static_cast<int>(a.planning().model_steps());
  }
  if (a.planning().has_time_us()) {
    if (absl::Status s =
            CheckIn("options.agent.planning.time_us", a.planning().time_us(), 0, true, 1e9, false);
        !s.ok()) {
      return s;
    }
    td->planning.max_seconds = a.planning().time_us() * 1e-6;
    // A time budget alone plans "as long as there is time left".
    if (!a.planning().has_model_steps()) {
      td->planning.max_transitions = std::numeric_limits<int>::max();
    }
  }
  // Every field was checked above; this backstop keeps a gap from reaching the agent.
  if (absl::Status s = td->Validate(); !s.ok()) {
    return Invalid("options.agent", absl::StrCat("is not accepted: ", s.message()));
  }
  return absl::OkStatus();
}

// The weight table holds its weights for every action, and a checkpoint stores them as one
// SQLite value, which SQLite caps at 1e9 bytes: beyond 2^26 weights in all (512 MiB) the
// agent could never be checkpointed, and far beyond the memory its allocation throws (1024
// actions of 2^28 hashed weights each took the daemon down). Ask for hashing, or a smaller
// table, instead.
absl::Status CheckWeightBudget(const TileCodedQOptions& q, int state_dim, int num_actions) {
  constexpr int kMaxWeightsLog2 = 26;
  constexpr double kMaxWeights = double{1 << kMaxWeightsLog2};
  if (q.hash_size == 0) {
    double weights = q.num_tilings;
    for (int d = 0; d < state_dim; ++d) {
      weights *= q.tiles[d] + 1;
    }
    if (weights * num_actions > kMaxWeights) {
      return Invalid("options.agent.tile_coding",
                     absl::StrCat("needs ", weights, " dense weights per action, ",
                                  weights * num_actions, " for the ", num_actions,
                                  " actions (more than 2^", kMaxWeightsLog2, "): set hash_size"));
    }
  } else if (static_cast<double>(q.hash_size) * num_actions > kMaxWeights) {
    return Invalid(
        "options.agent.tile_coding.hash_size",
        absl::StrCat("must be at most 2^", kMaxWeightsLog2, " / ", num_actions,
                     " actions = ", (1u << kMaxWeightsLog2) / num_actions, ", got ", q.hash_size));
  }
  return absl::OkStatus();
}

absl::Status MakeTileCoding(const v1::TileCoding& t, int state_dim, int num_actions,
                            TileCodedQOptions* q) {
  if (!t.tiles().empty()) {
    if (t.tiles_size() != state_dim) {
      return Invalid(
          "options.agent.tile_coding.tiles",
          absl::StrCat("needs ", state_dim, " entries (one per state dimension) or none, got ",
                       t.tiles_size()));
    }
    for (int i = 0; i < t.tiles_size(); ++i) {
      if (t.tiles(i) < 1 || t.tiles(i) > 100000) {
        return Invalid(absl::StrCat("options.agent.tile_coding.tiles[", i, "]"),
                       absl::StrCat("must be in [1, 100000], got ", t.tiles(i)));
      }
      q->tiles.push_back(static_cast<int>(t.tiles(i)));
    }
  }
  if (t.has_tilings()) {
    if (t.tilings() < 1 || t.tilings() > 1024) {
      return Invalid("options.agent.tile_coding.tilings",
                     absl::StrCat("must be in [1, 1024], got ", t.tilings()));
    }
    q->num_tilings = static_cast<int>(t.tilings());
  }
  switch (t.displacement()) {
    case v1::TILE_DISPLACEMENT_UNSPECIFIED:
    case v1::TILE_DISPLACEMENT_RANDOM:
      q->displacement = TileDisplacement::kRandom;
      break;
    case v1::TILE_DISPLACEMENT_UNIFORM:
      q->displacement = TileDisplacement::kUniform;
      break;
    default:
      return Invalid("options.agent.tile_coding.displacement",
                     absl::StrCat("is not a known TileDisplacement: ", t.displacement()));
  }
  q->hash_size = t.hash_size();
  // Unset tiles are sized to the dimension, hashed when a dense table would outgrow the budget
  // (unless the tilings or the hashing are given): the thesis' 30 x 30 on a 2-D state.
  if (t.tiles().empty()) {
    absl::StatusOr<TileCodedQOptions> sized = DefaultTileCoding(state_dim, num_actions);
    if (!sized.ok()) return Invalid("options.agent.tile_coding", sized.status().message());
    q->tiles = sized->tiles;
    if (t.hash_size() == 0 && !t.has_tilings()) q->hash_size = sized->hash_size;
  }
  q->init_low = q->init_high = kDefaultInitialValue;
  if (t.has_init_low()) q->init_low = t.init_low();
  if (t.has_init_high()) q->init_high = t.init_high();
  if (!std::isfinite(q->init_low) || !std::isfinite(q->init_high) || q->init_low > q->init_high) {
    return Invalid("options.agent.tile_coding",
                   absl::StrCat("needs finite init_low <= init_high, got ", q->init_low, " and ",
                                q->init_high));
  }
  return CheckWeightBudget(*q, state_dim, num_actions);
}

absl::Status MakePsOptions(const v1::PrioritizedSweepingOptions& ps,
                           PrioritizedSweepingOptions* out) {
  if (ps.has_queue_capacity()) {
    if (ps.queue_capacity() < 1 || ps.queue_capacity() > 10000000) {
      return Invalid("options.agent.prioritized_sweeping.queue_capacity",
                     absl::StrCat("must be in [1, 10000000], got ", ps.queue_capacity()));
    }
    out->queue_capacity = ps.queue_capacity();
  }
  if (ps.has_min_priority()) {
    if (std::isnan(ps.min_priority()) || ps.min_priority() < 0 || std::isinf(ps.min_priority())) {
      return Invalid("options.agent.prioritized_sweeping.min_priority",
                     absl::StrCat("must be finite and >= 0, got ", ps.min_priority()));
    }
    out->min_priority = ps.min_priority();
  }
  return absl::OkStatus();
}

absl::Status MakeDynaOptions(const v1::AgentOptions& a, DynaOptions* dyna) {
  switch (a.planning_start()) {
    case v1::PLANNING_START_UNSPECIFIED:
    case v1::PLANNING_START_VISITED:
      dyna->start = PlanningStart::kVisited;
      break;
    case v1::PLANNING_START_UNIFORM:
      dyna->start = PlanningStart::kUniform;
      break;
    default:
      return Invalid("options.agent.planning_start",
                     absl::StrCat("is not a known PlanningStart: ", a.planning_start()));
  }
  dyna->perturbation = kDefaultPlanningPerturbation;
  if (a.has_planning_perturbation()) {
    if (absl::Status s = CheckIn("options.agent.planning_perturbation", a.planning_perturbation(),
                                 0, false, 1, false);
        !s.ok()) {
      return s;
    }
    dyna->perturbation = a.planning_perturbation();
  }
  return absl::OkStatus();
}

absl::StatusOr<AgentConfig> MakeAgentConfig(const v1::AgentOptions& a, int state_dim,
                                            int num_actions, const LearnedModelOptions& model) {
  AgentConfig config;
  absl::StatusOr<AgentKind> kind = MakeKind(a.algorithm());
  if (!kind.ok()) return kind.status();
  config.kind = *kind;
  config.model = model;
  if (absl::Status s = MakeRule(a, config.kind, &config.td); !s.ok()) return s;
  // An empty options.model.interval_limit means no limit, for every algorithm.
  config.limit = IntervalLimit::kNone;
  if (absl::Status s = MakeTdOptions(a, config.kind, &config.td); !s.ok()) return s;
  if (absl::Status s = MakeTileCoding(a.tile_coding(), state_dim, num_actions, &config.q);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = MakePsOptions(a.prioritized_sweeping(), &config.ps); !s.ok()) return s;
  if (absl::Status s = MakeDynaOptions(a, &config.dyna); !s.ok()) return s;
  const uint64_t seed = a.has_seed() ? a.seed() : 1;
  config.q.seed = seed;  // the value function uses seed and seed + 1
  config.td.seed = seed + 2;
  return config;
}

// ToProto's parts, the inverses of the Make* above.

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
      "dyna-exact plans with the simulator itself, which the server does not have");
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

void WriteTask(const RemoteTaskOptions& task, v1::SessionOptions* options) {
  const StateSpace& space = task.space;
  for (int d = 0; d < space.dim(); ++d) {
    v1::StateDimension* dim = options->add_state();
    if (d < static_cast<int>(task.names.size())) dim->set_name(task.names[d]);
    dim->set_lower(space.lower[d]);
    dim->set_upper(space.upper[d]);
    dim->set_periodic(space.is_periodic(d));
  }
  for (const std::vector<double>& values : task.actions) {
    options->add_actions()->mutable_values()->Add(values.begin(), values.end());
  }
  options->mutable_goal()->mutable_lower()->Add(task.goal_lower.begin(), task.goal_lower.end());
  options->mutable_goal()->mutable_upper()->Add(task.goal_upper.begin(), task.goal_upper.end());
  for (const StateBox& goal : task.goals) {
    v1::Box* box = options->add_goals();
    box->mutable_lower()->Add(goal.lower.begin(), goal.lower.end());
    box->mutable_upper()->Add(goal.upper.begin(), goal.upper.end());
  }
  if (!task.safe.lower.empty()) {
    options->mutable_safe()->mutable_lower()->Add(task.safe.lower.begin(), task.safe.lower.end());
    options->mutable_safe()->mutable_upper()->Add(task.safe.upper.begin(), task.safe.upper.end());
  }
  const KnownReward& reward = task.reward;
  if (reward.kind == RewardKind::kLearned) return;
  v1::DeclaredReward* r = options->mutable_reward();
  if (reward.kind == RewardKind::kConstant) {
    r->mutable_constant()->set_step(reward.step);
  } else {
    r->mutable_quadratic()->mutable_state_weights()->Add(reward.state_weights.begin(),
                                                         reward.state_weights.end());
    r->mutable_quadratic()->mutable_action_weights()->Add(reward.action_weights.begin(),
                                                          reward.action_weights.end());
  }
  if (reward.goal.has_value()) r->set_goal_reward(*reward.goal);
  if (reward.failure.has_value()) r->set_failure_reward(*reward.failure);
}

absl::Status WriteModel(const LearnedModelOptions& model, bool reward_declared,
                        v1::ModelOptions* m) {
  if (model.known_reward != reward_declared) {
    return absl::InvalidArgumentError(
        "the API's model uses the known reward exactly when the session declares one (reward)");
  }
  m->set_k(model.k);
  m->set_norm(ToNorm(model.norm));
  m->mutable_state_scales()->Add(model.state_scales.begin(), model.state_scales.end());
  m->mutable_action_scales()->Add(model.action_scales.begin(), model.action_scales.end());
  m->set_confidence(model.confidence);
  m->mutable_interval_limit()->Add(model.interval_limit.begin(), model.interval_limit.end());
  m->set_reward_interval_limit(model.reward_interval_limit);
  m->set_reject_outliers(model.reject_outliers);
  if (model.reject_outliers) m->set_outlier_threshold(model.outlier_threshold);
  m->set_capacity(model.capacity);
  m->set_learn_termination(model.learn_termination);
  m->set_clamp_reward(model.clamp_reward);
  m->set_termination_interval_limit(model.termination_interval_limit);
  return absl::OkStatus();
}

void WriteTd(const TdAgentOptions& td, v1::AgentOptions* agent) {
  agent->set_rule(td.rule == TdRule::kSarsa ? v1::TD_RULE_SARSA : v1::TD_RULE_Q_LEARNING);
  agent->set_alpha(td.alpha);
  agent->set_gamma(td.gamma);
  agent->mutable_exploration()->set_initial(td.epsilon.initial);
  agent->mutable_exploration()->set_decay(td.epsilon.decay);
  agent->mutable_exploration()->set_minimum(td.epsilon.minimum);
  // A time budget alone is read as the most transitions an int counts: written back as time
  // alone, as model_steps it would be out of range.
  const bool time_alone = std::isfinite(td.planning.max_seconds) &&
                          td.planning.max_transitions == std::numeric_limits<int>::max();
  if (!time_alone) agent->mutable_planning()->set_model_steps(td.planning.max_transitions);
  if (std::isfinite(td.planning.max_seconds)) {
    agent->mutable_planning()->set_time_us(td.planning.max_seconds * 1e6);
  }
}

void WriteTileCoding(const TileCodedQOptions& q, v1::TileCoding* tiles) {
  tiles->mutable_tiles()->Add(q.tiles.begin(), q.tiles.end());
  tiles->set_tilings(q.num_tilings);
  tiles->set_displacement(q.displacement == TileDisplacement::kRandom
                              ? v1::TILE_DISPLACEMENT_RANDOM
                              : v1::TILE_DISPLACEMENT_UNIFORM);
  tiles->set_hash_size(q.hash_size);
  tiles->set_init_low(q.init_low);
  tiles->set_init_high(q.init_high);
}

absl::Status WriteAgent(const AgentConfig& config, v1::AgentOptions* agent) {
  absl::StatusOr<v1::Algorithm> algorithm = ToAlgorithm(config.kind);
  if (!algorithm.ok()) return algorithm.status();
  if (config.td.planning.max_transitions < 0) {
    return absl::InvalidArgumentError(
        "the planning budget must be >= 0: the API counts model steps");
  }
  if (config.td.seed != config.q.seed + 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("the API's one seed s means value-function seed s and agent seed s + 2; got ",
                     config.q.seed, " and ", config.td.seed));
  }
  agent->set_algorithm(*algorithm);
  WriteTd(config.td, agent);
  WriteTileCoding(config.q, agent->mutable_tile_coding());
  agent->mutable_prioritized_sweeping()->set_queue_capacity(config.ps.queue_capacity);
  agent->mutable_prioritized_sweeping()->set_min_priority(config.ps.min_priority);
  agent->set_seed(config.q.seed);
  agent->set_planning_start(config.dyna.start == PlanningStart::kVisited
                                ? v1::PLANNING_START_VISITED
                                : v1::PLANNING_START_UNIFORM);
  agent->set_planning_perturbation(config.dyna.perturbation);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<SessionConfig> ConfigFromStoredOptions(absl::string_view bytes) {
  v1::SessionOptions options;
  if (!options.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    return absl::DataLossError("the stored options do not parse as dynamem.v1.SessionOptions");
  }
  return FromProto(options);
}

absl::StatusOr<ChosenOptions> ChooseStoredOptions(absl::string_view bytes) {
  absl::StatusOr<SessionConfig> config = ConfigFromStoredOptions(bytes);
  if (!config.ok()) return config.status();
  absl::StatusOr<v1::SessionOptions> chosen = ToProto(*config);
  if (!chosen.ok()) return absl::InternalError(chosen.status().message());
  // Stored, a capacity of 0 is unbounded with or without the flag; written, it says so.
  chosen->mutable_model()->set_unbounded_capacity(config->model.capacity == 0);
  return ChosenOptions{chosen->SerializeAsString(), *std::move(config)};
}

absl::Status CapacityLimits::Validate() const {
  if (max_capacity > kMaxCapacity) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_capacity must be 0 (no maximum) or at most 2^31, got ", max_capacity));
  }
  const uint64_t high = max_capacity == 0 ? kMaxCapacity : max_capacity;
  if (default_capacity < kMinDefaultCapacity || default_capacity > high) {
    return absl::InvalidArgumentError(absl::StrCat("default_capacity must be in [",
                                                   kMinDefaultCapacity, ", ", high,
                                                   "] (max_capacity), got ", default_capacity));
  }
  return absl::OkStatus();
}

absl::Status CheckCapacity(const SessionConfig& config, const CapacityLimits& limits,
                           absl::string_view field) {
  const uint64_t capacity = config.model.capacity;
  if (limits.max_capacity == 0 || (capacity != 0 && capacity <= limits.max_capacity)) {
    return absl::OkStatus();
  }
  if (capacity == 0) {
    return Invalid(field, absl::StrCat("must be at most ", limits.max_capacity,
                                       " on this daemon (--max_capacity): an unbounded memory "
                                       "needs a daemon without a maximum (--max_capacity=0)"));
  }
  return Invalid(field, absl::StrCat("must be at most ", limits.max_capacity,
                                     " on this daemon (--max_capacity), got ", capacity));
}

absl::StatusOr<ChosenOptions> ChooseNewOptions(absl::string_view bytes,
                                               const CapacityLimits& limits, uint64_t samples) {
  v1::SessionOptions options;
  if (!options.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    return Invalid("options", "do not parse as dynamem.v1.SessionOptions");
  }
  v1::ModelOptions* model = options.mutable_model();
  if (model->capacity() == 0 && !model->unbounded_capacity()) {
    if (samples > limits.default_capacity) {
      return Invalid(
          "options.model.capacity",
          absl::StrCat("is unset, but the session comes with ", samples,
                       " transitions, more than the default capacity ", limits.default_capacity,
                       " (--default_capacity) would keep: give a capacity, or "
                       "unbounded_capacity on a daemon with --max_capacity=0"));
    }
    model->set_capacity(limits.default_capacity);
  }
  absl::StatusOr<ChosenOptions> chosen = ChooseStoredOptions(options.SerializeAsString());
  if (!chosen.ok()) return chosen.status();
  if (absl::Status s = CheckCapacity(chosen->config, limits, "options.model.capacity"); !s.ok()) {
    return s;
  }
  return chosen;
}

absl::Status CheckName(absl::string_view name, absl::string_view field) {
  if (name.empty() || name.size() > kMaxNameBytes) {
    return Invalid(field,
                   absl::StrCat("must be 1 to ", kMaxNameBytes, " bytes, got ", name.size()));
  }
  for (const char c : name) {
    if (c <= ' ' || c > '~') {
      return Invalid(field, "must be printable ASCII without spaces");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SessionConfig> FromProto(const v1::SessionOptions& options) {
  SessionConfig config;
  absl::StatusOr<StateSpace> space = MakeStateSpace(options, &config.task.names);
  if (!space.ok()) return space.status();
  absl::StatusOr<std::vector<std::vector<double>>> actions = MakeActions(options);
  if (!actions.ok()) return actions.status();
  const int state_dim = space->dim();
  const int action_dim = static_cast<int>((*actions)[0].size());
  if (absl::Status s = CheckGoal(options.goal(), state_dim); !s.ok()) return s;
  if (absl::Status s = MakeBoxes(options, state_dim, &config.task); !s.ok()) return s;
  absl::StatusOr<KnownReward> reward = MakeReward(options, state_dim, action_dim);
  if (!reward.ok()) return reward.status();
  config.task.reward = *std::move(reward);
  absl::StatusOr<LearnedModelOptions> model =
      MakeModelOptions(options.model(), state_dim, action_dim);
  if (!model.ok()) return model.status();

  config.task.space = *std::move(space);
  config.task.actions = *std::move(actions);
  config.task.goal_lower.assign(options.goal().lower().begin(), options.goal().lower().end());
  config.task.goal_upper.assign(options.goal().upper().begin(), options.goal().upper().end());
  config.model = *std::move(model);
  config.model.known_reward = config.task.reward.kind != RewardKind::kLearned;
  // The model's own check, against the task (scales, k, capacity).
  if (absl::StatusOr<std::unique_ptr<LearnedModel>> probe =
          LearnedModel::Create(RemoteTask(config.task), config.model);
      !probe.ok()) {
    return Invalid("options.model", absl::StrCat("is not accepted: ", probe.status().message()));
  }
  if (options.agent().algorithm() != v1::ALGORITHM_NONE) {
    absl::StatusOr<AgentConfig> agent = MakeAgentConfig(
        options.agent(), state_dim, static_cast<int>(config.task.actions.size()), config.model);
    if (!agent.ok()) return agent.status();
    config.agent = *std::move(agent);
  }
  return config;
}

absl::StatusOr<v1::SessionOptions> ToProto(const SessionConfig& config) {
  v1::SessionOptions options;
  WriteTask(config.task, &options);
  if (absl::Status s = WriteModel(config.model, config.task.reward.kind != RewardKind::kLearned,
                                  options.mutable_model());
      !s.ok()) {
    return s;
  }
  if (!config.agent.has_value()) {
    options.mutable_agent()->set_algorithm(v1::ALGORITHM_NONE);
    return options;
  }
  if (absl::Status s = WriteAgent(*config.agent, options.mutable_agent()); !s.ok()) return s;
  return options;
}

}  // namespace dynamem
