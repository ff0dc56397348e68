#include "core/model/transition_model.h"

#include <cmath>
#include <string>
#include <system_error>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "core/util/validate.h"

namespace dynamem {
namespace {

absl::Status CheckOptional(const std::vector<double>& values, int dim, absl::string_view field,
                           bool allow_zero) {
  if (values.empty()) return absl::OkStatus();
  if (static_cast<int>(values.size()) != dim) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": has ", values.size(), " entries, expected 0 or ", dim));
  }
  for (size_t i = 0; i < values.size(); ++i) {
    const double v = values[i];
    if (!std::isfinite(v) || v < 0.0 || (!allow_zero && v == 0.0)) {
      return absl::InvalidArgumentError(absl::StrCat(field, "[", i, "]: must be finite and ",
                                                     allow_zero ? ">= 0" : "> 0", ", got ", v));
    }
  }
  return absl::OkStatus();
}

// The metric over [state part, action part] (s or s', then a).
MetricOptions InputMetric(const TransitionModelOptions& o) {
  MetricOptions metric;
  metric.norm = o.norm;
  if (!o.state_scales.empty() || !o.action_scales.empty()) {
    metric.scales = o.state_scales.empty() ? std::vector<double>(o.state_dim, 1.0) : o.state_scales;
    if (o.action_scales.empty()) {
      metric.scales.insert(metric.scales.end(), o.action_dim, 1.0);
    } else {
      metric.scales.insert(metric.scales.end(), o.action_scales.begin(), o.action_scales.end());
    }
  }
  if (!o.state_periods.empty()) {
    metric.periods = o.state_periods;
    metric.periods.insert(metric.periods.end(), o.action_dim, 0.0);
  }
  return metric;
}

// The periodic outputs of a model whose first state_dim outputs are a state predicted from an
// input that starts with a state: each periodic state dimension is its own reference.
std::vector<PeriodicOutput> PeriodicStates(const TransitionModelOptions& o) {
  std::vector<PeriodicOutput> periodic;
  for (int i = 0; i < static_cast<int>(o.state_periods.size()); ++i) {
    if (o.state_periods[i] > 0.0) periodic.push_back({i, o.state_periods[i], i});
  }
  return periodic;
}

absl::Status Prefixed(absl::string_view prefix, const absl::Status& status) {
  if (status.ok()) return status;
  return absl::Status(status.code(), absl::StrCat(prefix, status.message()));
}

}  // namespace

absl::Status TransitionModelOptions::Validate() const {
  if (state_dim < 1 || state_dim > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("state_dim: must be in [1, 4096], got ", state_dim));
  }
  if (action_dim < 1 || action_dim > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("action_dim: must be in [1, 4096], got ", action_dim));
  }
  if (absl::Status s = CheckOptional(state_scales, state_dim, "state_scales", false); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckOptional(action_scales, action_dim, "action_scales", false); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckOptional(state_periods, state_dim, "state_periods", true); !s.ok()) {
    return s;
  }
  if (!forward.periodic_outputs.empty()) {
    return absl::InvalidArgumentError(
        "forward.periodic_outputs: must be empty; periodic outputs follow from state_periods");
  }
  if (!inverse.periodic_outputs.empty()) {
    return absl::InvalidArgumentError(
        "inverse.periodic_outputs: must be empty; periodic outputs follow from state_periods");
  }
  const int input_dim = state_dim + action_dim;
  if (absl::Status s = forward.Validate(input_dim, state_dim + 1); !s.ok()) {
    return Prefixed("forward.", s);
  }
  if (absl::Status s = inverse.Validate(input_dim, state_dim); !s.ok()) {
    return Prefixed("inverse.", s);
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<TransitionModel>> TransitionModel::Create(
    const TransitionModelOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  MemoryOptions memory_options;
  memory_options.input_dim = options.state_dim + options.action_dim;
  memory_options.capacity = options.capacity;
  memory_options.metric = InputMetric(options);
  memory_options.search = options.search;

  memory_options.output_dim = options.state_dim + 1;
  absl::StatusOr<std::unique_ptr<Memory>> forward_memory = Memory::Create(memory_options);
  if (!forward_memory.ok()) return forward_memory.status();
  std::unique_ptr<Memory> inverse_memory;
  if (options.lead_ins) {
    memory_options.output_dim = options.state_dim;
    absl::StatusOr<std::unique_ptr<Memory>> created = Memory::Create(memory_options);
    if (!created.ok()) return created.status();
    inverse_memory = *std::move(created);
  }

  LlrOptions forward = options.forward;
  forward.periodic_outputs = PeriodicStates(options);
  LlrOptions inverse = options.inverse;
  inverse.periodic_outputs = forward.periodic_outputs;
  if (inverse.interval_limit.empty() && !forward.interval_limit.empty()) {
    inverse.interval_limit.assign(forward.interval_limit.begin(),
                                  forward.interval_limit.begin() + options.state_dim);
  }
  absl::StatusOr<LlrModel> forward_model = LlrModel::Create(**forward_memory, forward);
  if (!forward_model.ok()) return Prefixed("forward.", forward_model.status());
  std::optional<LlrModel> inverse_model;
  if (inverse_memory != nullptr) {
    absl::StatusOr<LlrModel> created = LlrModel::Create(*inverse_memory, inverse);
    if (!created.ok()) return Prefixed("inverse.", created.status());
    inverse_model = *std::move(created);
  }
  return std::unique_ptr<TransitionModel>(
      new TransitionModel(options, *std::move(forward_memory), std::move(inverse_memory),
                          *std::move(forward_model), std::move(inverse_model)));
}

TransitionModel::TransitionModel(const TransitionModelOptions& options,
                                 std::unique_ptr<Memory> forward_memory,
                                 std::unique_ptr<Memory> inverse_memory, LlrModel forward_model,
                                 std::optional<LlrModel> inverse_model)
    : options_(options),
      forward_memory_(std::move(forward_memory)),
      inverse_memory_(std::move(inverse_memory)),
      forward_model_(std::move(forward_model)),
      inverse_model_(std::move(inverse_model)) {}

absl::InlinedVector<double, 32> TransitionModel::Concat(absl::Span<const double> first,
                                                        absl::Span<const double> second) {
  absl::InlinedVector<double, 32> joined(first.begin(), first.end());
  joined.insert(joined.end(), second.begin(), second.end());
  return joined;
}

absl::StatusOr<SampleId> TransitionModel::AddTransition(absl::Span<const double> state,
                                                        absl::Span<const double> action,
                                                        double reward,
                                                        absl::Span<const double> next_state,
                                                        std::vector<SampleId>* evicted) {
  // Checked here, so that neither memory can refuse the sample after the other took it.
  if (absl::Status s = CheckFiniteVector(state, options_.state_dim, "state"); !s.ok()) return s;
  if (absl::Status s = CheckFiniteVector(action, options_.action_dim, "action"); !s.ok()) return s;
  if (absl::Status s = CheckFiniteVector(next_state, options_.state_dim, "next_state"); !s.ok()) {
    return s;
  }
  if (!std::isfinite(reward)) {
    return absl::InvalidArgumentError(absl::StrCat("reward: must be finite, got ", reward));
  }
  absl::InlinedVector<double, 32> forward_output(next_state.begin(), next_state.end());
  forward_output.push_back(reward);
  absl::StatusOr<SampleId> id =
      forward_memory_->Add(Concat(state, action), forward_output, evicted);
  if (!id.ok()) return id.status();
  // Same capacity and the same ids in the same order: the inverse memory evicts the same ids.
  if (inverse_memory_ != nullptr) {
    if (absl::Status s = inverse_memory_->AddWithId(*id, Concat(next_state, action), state);
        !s.ok()) {
      return s;
    }
  }
  return id;
}

void TransitionModel::DeferIndexing() {
  forward_memory_->DeferIndexing();
  if (inverse_memory_ != nullptr) inverse_memory_->DeferIndexing();
}

void TransitionModel::IndexDeferred() {
  // A new model's memories are empty: no thread to start for them.
  if (inverse_memory_ == nullptr || inverse_memory_->size() == 0) {
    if (inverse_memory_ != nullptr) inverse_memory_->IndexDeferred();
    forward_memory_->IndexDeferred();
    return;
  }
  // The memories share nothing, and building their trees is most of a restart's replay: the
  // lead-in memory's on a thread of its own (in turn if none can be started).
  std::thread inverse;
  try {
    inverse = std::thread([this] { inverse_memory_->IndexDeferred(); });
  } catch (const std::system_error&) {
    inverse_memory_->IndexDeferred();
  }
  // Joined on every way out: a joinable thread's destructor would terminate the process.
  struct Joiner {
    std::thread& thread;
    ~Joiner() {
      if (thread.joinable()) thread.join();
    }
  } joiner{inverse};
  forward_memory_->IndexDeferred();
}

absl::Status TransitionModel::CheckLeadIns(absl::string_view caller) const {
  if (has_lead_ins()) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat(
      caller, ": this model keeps no lead-ins (it was created with lead_ins = false)"));
}

absl::StatusOr<Prediction> TransitionModel::PredictNext(absl::Span<const double> state,
                                                        absl::Span<const double> action) const {
  if (absl::Status s = CheckFiniteVector(state, options_.state_dim, "state"); !s.ok()) return s;
  if (absl::Status s = CheckFiniteVector(action, options_.action_dim, "action"); !s.ok()) return s;
  return forward_model_.Predict(Concat(state, action));
}

absl::StatusOr<std::vector<LeadIn>> TransitionModel::LeadIns(
    absl::Span<const double> target_state, absl::Span<const std::vector<double>> actions) const {
  if (absl::Status s = CheckLeadIns("TransitionModel::LeadIns"); !s.ok()) return s;
  if (absl::Status s = CheckFiniteVector(target_state, options_.state_dim, "target_state");
      !s.ok()) {
    return s;
  }
  std::vector<LeadIn> lead_ins(actions.size());
  for (size_t i = 0; i < actions.size(); ++i) {
    if (absl::Status s =
            CheckFiniteVector(actions[i], options_.action_dim, absl::StrCat("actions[", i, "]"));
        !s.ok()) {
      return s;
    }
    lead_ins[i].action = actions[i];
    if (absl::Status s =
            inverse_model_->Predict(Concat(target_state, actions[i]), &lead_ins[i].state);
        !s.ok()) {
      return s;
    }
  }
  return lead_ins;
}

}  // namespace dynamem
