#include "core/rl/td_agent.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/validate.h"

namespace dynamem {

absl::Status TdAgentOptions::Validate() const {
  if (!(alpha > 0.0 && alpha <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("TdAgentOptions.alpha must be in (0, 1], got ", alpha));
  }
  if (!(gamma >= 0.0 && gamma <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("TdAgentOptions.gamma must be in [0, 1], got ", gamma));
  }
  if (absl::Status s = epsilon.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("TdAgentOptions.epsilon: ", s.message()));
  }
  if (absl::Status s = planning.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("TdAgentOptions.planning: ", s.message()));
  }
  return absl::OkStatus();
}

absl::Status TdAgent::CheckArguments(const TdAgentOptions& options, const QFunction* q) {
  if (q == nullptr) return absl::InvalidArgumentError("TdAgent: the QFunction must not be null");
  return options.Validate();
}

absl::StatusOr<std::unique_ptr<TdAgent>> TdAgent::Create(const TdAgentOptions& options,
                                                         std::unique_ptr<QFunction> q) {
  if (absl::Status s = CheckArguments(options, q.get()); !s.ok()) return s;
  return std::unique_ptr<TdAgent>(new TdAgent(options, std::move(q)));
}

TdAgent::TdAgent(const TdAgentOptions& options, std::unique_ptr<QFunction> q)
    : options_(options),
      q_(std::move(q)),
      rng_(options.seed),
      state_(q_->state_dim(), 0.0),
      values_(q_->num_actions(), 0.0) {}

absl::Status TdAgent::CheckState(absl::Span<const double> state, const char* field) const {
  return CheckFiniteVector(state, q_->state_dim(), field);
}

absl::StatusOr<int> TdAgent::Start(absl::Span<const double> state) {
  if (absl::Status s = CheckState(state, "TdAgent::Start state"); !s.ok()) return s;
  epsilon_ = options_.epsilon.At(static_cast<int>(counters_.trials));
  ++counters_.trials;
  in_trial_ = true;
  std::copy(state.begin(), state.end(), state_.begin());
  q_->Encode(state_, &features_);
  q_->Values(features_, absl::MakeSpan(values_));
  action_ = EpsilonGreedyAction(values_, epsilon_, rng_);
  PlanContext context;
  context.current_state = state_;
  context.current_action = action_;
  if (absl::Status s = RunPlan(context); !s.ok()) return s;
  return action_;
}

double TdAgent::Target(double reward, absl::Span<const double> next_state, bool terminal,
                       int* next_action) {
  if (terminal) return reward;
  q_->Encode(next_state, &next_features_);
  q_->Values(next_features_, absl::MakeSpan(values_));
  *next_action = EpsilonGreedyAction(values_, epsilon_, rng_);
  const double bootstrap = options_.rule == TdRule::kSarsa
                               ? values_[*next_action]
                               : *std::max_element(values_.begin(), values_.end());
  return reward + options_.gamma * bootstrap;
}

absl::StatusOr<int> TdAgent::Step(double reward, absl::Span<const double> next_state) {
  if (!in_trial_) {
    return absl::FailedPreconditionError("TdAgent::Step: no trial running (call Start first)");
  }
  if (absl::Status s = CheckState(next_state, "TdAgent::Step next_state"); !s.ok()) return s;
  int next_action = -1;
  if (absl::Status s = LearnAndPlan(reward, next_state, /*terminal=*/false,
                                    /*trial_continues=*/true, &next_action);
      !s.ok()) {
    return s;
  }
  std::copy(next_state.begin(), next_state.end(), state_.begin());
  std::swap(features_, next_features_);
  action_ = next_action;
  return action_;
}

absl::Status TdAgent::End(double reward, absl::Span<const double> next_state, bool terminal) {
  if (!in_trial_) {
    return absl::FailedPreconditionError("TdAgent::End: no trial running (call Start first)");
  }
  if (absl::Status s = CheckState(next_state, "TdAgent::End next_state"); !s.ok()) return s;
  in_trial_ = false;
  // After truncation SARSA bootstraps with the action the policy would take next.
  int unused_action = -1;
  return LearnAndPlan(reward, next_state, terminal, /*trial_continues=*/false, &unused_action);
}

absl::Status TdAgent::LearnAndPlan(double reward, absl::Span<const double> next_state,
                                   bool terminal, bool trial_continues, int* next_action) {
  const double target = Target(reward, next_state, terminal, next_action);
  ++counters_.real_updates;
  const double delta = q_->Update(features_, action_, target, options_.alpha);
  PlanContext context;
  context.has_transition = true;
  context.state = state_;
  context.action = action_;
  context.reward = reward;
  context.next_state = next_state;
  context.terminal = terminal;
  context.delta = delta;
  context.current_state = next_state;
  context.current_action = trial_continues ? *next_action : -1;
  return RunPlan(context);
}

absl::Status TdAgent::RunPlan(const PlanContext& context) {
  PlanningBudget budget(options_.planning);
  return Plan(context, budget);
}

absl::Status TdAgent::Plan(const PlanContext& context, PlanningBudget& budget) {
  return absl::OkStatus();
}

double TdAgent::ValueOf(absl::Span<const double> state, int action) {
  q_->Encode(state, &plan_features_);
  return q_->Value(plan_features_, action);
}

double TdAgent::BootstrapValue(absl::Span<const double> state) {
  q_->Encode(state, &plan_features_);
  q_->Values(plan_features_, absl::MakeSpan(values_));
  if (options_.rule == TdRule::kQLearning) return *std::max_element(values_.begin(), values_.end());
  return values_[EpsilonGreedyAction(values_, epsilon_, rng_)];
}

double TdAgent::ModelUpdateTowards(absl::Span<const double> state, int action, double target) {
  q_->Encode(state, &plan_features_);
  ++counters_.model_updates;
  return q_->Update(plan_features_, action, target, options_.alpha);
}

double TdAgent::ModelUpdate(absl::Span<const double> state, int action, double reward,
                            absl::Span<const double> next_state, bool terminal) {
  const double target = terminal ? reward : reward + options_.gamma * BootstrapValue(next_state);
  return ModelUpdateTowards(state, action, target);
}

}  // namespace dynamem
