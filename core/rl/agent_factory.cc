#include "core/rl/agent_factory.h"

#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/rl/dyna_agent.h"
#include "core/rl/exact_model.h"
#include "core/rl/look_ahead_dyna_agent.h"

namespace dynamem {
namespace {

struct KindName {
  AgentKind kind;
  absl::string_view name;
};
constexpr KindName kKindNames[] = {
    {AgentKind::kSarsa, "sarsa"},   {AgentKind::kQLearning, "qlearning"},
    {AgentKind::kDyna, "dyna"},     {AgentKind::kPs, "ps"},
    {AgentKind::kLaDyna, "ladyna"}, {AgentKind::kDynaExact, "dyna-exact"},
};

struct LimitName {
  IntervalLimit limit;
  absl::string_view name;
  double theta;
  double omega;
};
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr LimitName kLimitNames[] = {
    {IntervalLimit::kTight, "tight", 0.001, 0.01},
    {IntervalLimit::kResolution, "resolution", 0.01, 0.1},
    {IntervalLimit::kTile, "tile", 0.2094, 2.0944},
    {IntervalLimit::kNone, "none", kInf, kInf},
};

}  // namespace

absl::StatusOr<AgentKind> ParseAgentKind(absl::string_view name) {
  for (const KindName& k : kKindNames) {
    if (k.name == name) return k.kind;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "agent kind must be one of sarsa, qlearning, dyna, ps, ladyna, dyna-exact; got '", name,
      "'"));
}

absl::string_view AgentKindName(AgentKind kind) {
  for (const KindName& k : kKindNames) {
    if (k.kind == kind) return k.name;
  }
  return "unknown";
}

absl::StatusOr<IntervalLimit> ParseIntervalLimit(absl::string_view name) {
  for (const LimitName& l : kLimitNames) {
    if (l.name == name) return l.limit;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "interval limit must be one of tight, resolution, tile, none; got '", name, "'"));
}

absl::string_view IntervalLimitName(IntervalLimit limit) {
  for (const LimitName& l : kLimitNames) {
    if (l.limit == limit) return l.name;
  }
  return "unknown";
}

bool UsesLearnedModel(AgentKind kind) {
  return kind == AgentKind::kDyna || kind == AgentKind::kPs || kind == AgentKind::kLaDyna;
}

bool UsesLeadIns(AgentKind kind) { return kind == AgentKind::kPs; }

absl::StatusOr<std::vector<double>> IntervalLimitValues(IntervalLimit limit, int state_dim) {
  if (limit == IntervalLimit::kNone) return std::vector<double>(state_dim, kInf);
  if (state_dim != 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("interval limit '", IntervalLimitName(limit),
                     "' is the pendulum's [theta, omega] limit and needs state_dim 2, got ",
                     state_dim, "; use 'none' or LearnedModelOptions.interval_limit"));
  }
  for (const LimitName& l : kLimitNames) {
    if (l.limit == limit) return std::vector<double>{l.theta, l.omega};
  }
  return absl::InvalidArgumentError("interval limit: unknown value");
}

absl::StatusOr<std::unique_ptr<TdAgent>> MakeAgent(const AgentConfig& config, const Task& task,
                                                   const Dynamics* exact_dynamics) {
  absl::StatusOr<std::unique_ptr<LinearQFunction>> q = MakeTileCodedQ(task, config.q);
  if (!q.ok()) return q.status();
  TdAgentOptions td = config.td;
  if (config.kind == AgentKind::kSarsa || config.kind == AgentKind::kQLearning) {
    td.rule = config.kind == AgentKind::kSarsa ? TdRule::kSarsa : TdRule::kQLearning;
    absl::StatusOr<std::unique_ptr<TdAgent>> agent = TdAgent::Create(td, *std::move(q));
    return agent;
  }
  std::unique_ptr<Model> model;
  if (config.kind == AgentKind::kDynaExact) {
    if (exact_dynamics == nullptr) {
      return absl::InvalidArgumentError("MakeAgent: dyna-exact needs exact_dynamics");
    }
    absl::StatusOr<ExactModel> exact = ExactModel::Create(*exact_dynamics, task);
    if (!exact.ok()) return exact.status();
    model = std::make_unique<ExactModel>(*std::move(exact));
  } else {
    if (UsesLeadIns(config.kind) && !config.model.lead_ins) {
      return absl::InvalidArgumentError(
          "AgentConfig.model.lead_ins: prioritized sweeping needs the lead-in model; set it true");
    }
    LearnedModelOptions model_options = config.model;
    if (model_options.interval_limit.empty()) {
      absl::StatusOr<std::vector<double>> limit =
          IntervalLimitValues(config.limit, task.state_dim());
      if (!limit.ok()) return limit.status();
      model_options.interval_limit = *std::move(limit);
    }
    absl::StatusOr<std::unique_ptr<LearnedModel>> learned =
        LearnedModel::Create(task, model_options);
    if (!learned.ok()) return learned.status();
    model = *std::move(learned);
  }
  absl::StatusOr<std::unique_ptr<ModelBasedAgent>> agent;
  switch (config.kind) {
    case AgentKind::kDyna:
    case AgentKind::kDynaExact:
      agent = DynaAgent::Create(td, *std::move(q), std::move(model), task, config.dyna);
      break;
    case AgentKind::kPs:
      agent =
          PrioritizedSweepingAgent::Create(td, config.ps, *std::move(q), std::move(model), task);
      break;
    case AgentKind::kLaDyna:
      agent = LookAheadDynaAgent::Create(td, *std::move(q), std::move(model), task);
      break;
    default:
      return absl::InvalidArgumentError("MakeAgent: unknown agent kind");
  }
  if (!agent.ok()) return agent.status();
  if (config.on_model_update) (*agent)->set_model_update_observer(config.on_model_update);
  return std::unique_ptr<TdAgent>(*std::move(agent));
}

}  // namespace dynamem
