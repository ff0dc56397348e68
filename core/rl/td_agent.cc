#include "core/rl/td_agent.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <locale>
#include <sstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/checkpoint_codec.h"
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
    : options_(options), q_(std::move(q)), rng_(options.seed), values_(q_->num_actions(), 0.0) {}

absl::Status TdAgent::CheckState(absl::Span<const double> state, const char* field) const {
  return CheckFiniteVector(state, q_->state_dim(), field);
}

absl::Status TdAgent::CheckInTrial(const Episode& episode, const char* call) const {
  if (!episode.in_trial_) {
    return absl::FailedPreconditionError(
        absl::StrCat(call, ": no trial running (call Start first)"));
  }
  if (episode.agent_ != this) {
    return absl::FailedPreconditionError(
        absl::StrCat(call, ": the episode's trial runs on another agent"));
  }
  return absl::OkStatus();
}

double TdAgent::epsilon() const {
  return options_.epsilon.At(std::max<int64_t>(counters_.trials - 1, 0));
}

absl::StatusOr<int> TdAgent::Start(absl::Span<const double> state) {
  return Start(episode_, state);
}

absl::StatusOr<int> TdAgent::Step(double reward, absl::Span<const double> next_state) {
  return Step(episode_, reward, next_state);
}

absl::Status TdAgent::End(double reward, absl::Span<const double> next_state, bool terminal) {
  return End(episode_, reward, next_state, terminal);
}

absl::StatusOr<int> TdAgent::Start(Episode& episode, absl::Span<const double> state,
                                   Learning learning) {
  if (absl::Status s = CheckState(state, "TdAgent::Start state"); !s.ok()) return s;
  if (absl::Status s = Learn(episode); !s.ok()) return s;  // a step deferred before
  episode.agent_ = this;
  episode.epsilon_ = options_.epsilon.At(counters_.trials);
  ++counters_.trials;
  episode.in_trial_ = true;
  episode.state_.assign(state.begin(), state.end());
  q_->Encode(episode.state_, &episode.features_);
  q_->Values(episode.features_, absl::MakeSpan(values_));
  call_epsilon_ = episode.epsilon_;
  episode.action_ = EpsilonGreedyAction(values_, call_epsilon_, rng_);
  episode.pending_ = Episode::Pending::kStartPlan;
  if (learning == Learning::kNow) {
    if (absl::Status s = Learn(episode); !s.ok()) return s;
  }
  return episode.action_;
}

double TdAgent::Target(double reward, absl::Span<const double> next_state, bool terminal,
                       int* next_action) {
  if (terminal) return reward;
  q_->Encode(next_state, &next_features_);
  q_->Values(next_features_, absl::MakeSpan(values_));
  *next_action = EpsilonGreedyAction(values_, call_epsilon_, rng_);
  const double bootstrap = options_.rule == TdRule::kSarsa
                               ? values_[*next_action]
                               : *std::max_element(values_.begin(), values_.end());
  return reward + options_.gamma * bootstrap;
}

int TdAgent::Decide(Episode& episode, double reward, absl::Span<const double> next_state,
                    Termination termination, bool trial_continues) {
  const bool terminal = termination.terminal;
  call_epsilon_ = episode.epsilon_;
  int next_action = -1;
  episode.pending_target_ = Target(reward, next_state, terminal, &next_action);
  episode.pending_reward_ = reward;
  episode.pending_next_state_.assign(next_state.begin(), next_state.end());
  if (!terminal) std::swap(episode.pending_features_, next_features_);
  episode.pending_action_ = next_action;
  episode.pending_termination_ = termination;
  episode.pending_continues_ = trial_continues;
  episode.pending_ = Episode::Pending::kStep;
  return next_action;
}

absl::StatusOr<int> TdAgent::Step(Episode& episode, double reward,
                                  absl::Span<const double> next_state, Learning learning) {
  if (absl::Status s = Learn(episode); !s.ok()) return s;  // a step deferred before
  if (absl::Status s = CheckInTrial(episode, "TdAgent::Step"); !s.ok()) return s;
  if (absl::Status s = CheckState(next_state, "TdAgent::Step next_state"); !s.ok()) return s;
  const int next_action =
      Decide(episode, reward, next_state, /*terminal=*/false, /*trial_continues=*/true);
  if (learning == Learning::kNow) {
    if (absl::Status s = Learn(episode); !s.ok()) return s;
  }
  return next_action;
}

absl::Status TdAgent::End(Episode& episode, double reward, absl::Span<const double> next_state,
                          Termination termination) {
  if (absl::Status s = Learn(episode); !s.ok()) return s;  // a step deferred before
  if (absl::Status s = CheckInTrial(episode, "TdAgent::End"); !s.ok()) return s;
  if (absl::Status s = CheckState(next_state, "TdAgent::End next_state"); !s.ok()) return s;
  episode.in_trial_ = false;
  // After truncation SARSA bootstraps with the action the policy would take next.
  Decide(episode, reward, next_state, termination, /*trial_continues=*/false);
  return Learn(episode);
}

absl::Status TdAgent::Learn(Episode& episode) {
  if (episode.pending_ == Episode::Pending::kNone) return absl::OkStatus();
  if (episode.agent_ != this) {
    return absl::FailedPreconditionError(
        "TdAgent::Learn: the episode's learning is pending on another agent");
  }
  const Episode::Pending pending = episode.pending_;
  episode.pending_ = Episode::Pending::kNone;
  call_epsilon_ = episode.epsilon_;
  PlanContext context;
  if (pending == Episode::Pending::kStartPlan) {
    context.current_state = episode.state_;
    context.current_action = episode.action_;
    return RunPlan(context);
  }
  ++counters_.real_updates;
  const double delta = Apply(episode.features_, episode.action_, episode.pending_target_);
  context.has_transition = true;
  context.state = episode.state_;
  context.action = episode.action_;
  context.reward = episode.pending_reward_;
  context.next_state = episode.pending_next_state_;
  context.termination = episode.pending_termination_;
  context.delta = delta;
  context.current_state = episode.pending_next_state_;
  context.current_action = episode.pending_continues_ ? episode.pending_action_ : -1;
  const absl::Status planned = RunPlan(context);
  if (episode.pending_continues_) {
    std::swap(episode.state_, episode.pending_next_state_);
    std::swap(episode.features_, episode.pending_features_);
    episode.action_ = episode.pending_action_;
  }
  return planned;
}

absl::Status TdAgent::RunPlan(const PlanContext& context) {
  PlanningBudget budget(options_.planning, proceed_ ? &proceed_ : nullptr);
  return Plan(context, budget);
}

absl::Status TdAgent::Plan(const PlanContext& context, PlanningBudget& budget) {
  return absl::OkStatus();
}

absl::Status TdAgent::LearnTransition(absl::Span<const double> state, int action, double reward,
                                      absl::Span<const double> next_state,
                                      Termination termination) {
  if (absl::Status s = CheckState(state, "TdAgent::LearnTransition state"); !s.ok()) return s;
  if (action < 0 || action >= q_->num_actions()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "TdAgent::LearnTransition action must be in [0, ", q_->num_actions(), "), got ", action));
  }
  if (!std::isfinite(reward)) {
    return absl::InvalidArgumentError(
        absl::StrCat("TdAgent::LearnTransition reward must be finite, got ", reward));
  }
  if (absl::Status s = CheckState(next_state, "TdAgent::LearnTransition next_state"); !s.ok()) {
    return s;
  }
  if (absl::Status s = ObserveTransition(state, action, reward, next_state, termination); !s.ok()) {
    return s;
  }
  call_epsilon_ = epsilon();
  const double target =
      termination.terminal ? reward : reward + options_.gamma * BootstrapValue(next_state);
  ++counters_.real_updates;
  UpdateTowards(state, action, target);
  return absl::OkStatus();
}

absl::Status TdAgent::ObserveTransition(absl::Span<const double> state, int action, double reward,
                                        absl::Span<const double> next_state,
                                        Termination termination) {
  return absl::OkStatus();
}

absl::StatusOr<int> TdAgent::Act(absl::Span<const double> state, bool explore,
                                 absl::Span<double> values) {
  if (absl::Status s = CheckState(state, "TdAgent::Act state"); !s.ok()) return s;
  if (static_cast<int>(values.size()) != q_->num_actions()) {
    return absl::InvalidArgumentError(
        absl::StrCat("TdAgent::Act values must have num_actions = ", q_->num_actions(),
                     " entries, got ", values.size()));
  }
  q_->Encode(state, &plan_features_);
  q_->Values(plan_features_, values);
  return explore ? EpsilonGreedyAction(values, epsilon(), rng_) : GreedyAction(values);
}

double TdAgent::ValueOf(absl::Span<const double> state, int action) {
  q_->Encode(state, &plan_features_);
  return q_->Value(plan_features_, action);
}

double TdAgent::BootstrapValue(absl::Span<const double> state) {
  q_->Encode(state, &plan_features_);
  q_->Values(plan_features_, absl::MakeSpan(values_));
  if (options_.rule == TdRule::kQLearning) return *std::max_element(values_.begin(), values_.end());
  return values_[EpsilonGreedyAction(values_, call_epsilon_, rng_)];
}

double TdAgent::UpdateTowards(absl::Span<const double> state, int action, double target) {
  q_->Encode(state, &plan_features_);
  return Apply(plan_features_, action, target);
}

double TdAgent::Apply(const Features& features, int action, double target) {
  const int64_t refused = q_->refused_updates();
  const double delta = q_->Update(features, action, target, options_.alpha);
  counters_.refused_updates += q_->refused_updates() - refused;
  const double value = q_->Value(features, action);
  counters_.q_min = std::min(counters_.q_min, value);
  counters_.q_max = std::max(counters_.q_max, value);
  return delta;
}

double TdAgent::ModelUpdateTowards(absl::Span<const double> state, int action, double target) {
  ++counters_.model_updates;
  return UpdateTowards(state, action, target);
}

double TdAgent::ModelUpdate(absl::Span<const double> state, int action, double reward,
                            absl::Span<const double> next_state, double termination) {
  double target = reward;
  if (termination == 0.0) {
    // The expression of the thesis' agents, kept as it was so that their results stay the same
    // to the bit (a compiler may fuse its multiply and add).
    target = reward + options_.gamma * BootstrapValue(next_state);
  } else if (termination < 1.0) {
    target = reward + (1.0 - termination) * options_.gamma * BootstrapValue(next_state);
  }
  return ModelUpdateTowards(state, action, target);
}

// The checkpoint, in the encoding of core/util/checkpoint_codec.h. The header and the trailing
// checksum keep their places in every format version, so that a reader can tell damaged bytes
// (DATA_LOSS) from a version it does not know (INVALID_ARGUMENT):
//   magic "dynamemA" (8 bytes) | format version (u32) | total size in bytes, checksum included
//   (u64)
//   counters: trials, real_updates, model_updates, model_discarded (i64 each)
//   random generator: bytes, the standard text form of std::mt19937_64 (its state words and
//     position, integers, so exact) in the classic locale
//   value function: bytes (QFunction::SaveWeights)
//   planning state: bytes (SavePlanningState; empty for agents that keep none)
//   checksum: Fingerprint64 of every byte before it (u64)
namespace {

constexpr absl::string_view kCheckpointMagic = "dynamemA";
constexpr uint32_t kCheckpointVersion = 1;
constexpr size_t kCheckpointHeader = 8 + 4 + 8;
constexpr size_t kChecksumSize = 8;

std::string RngText(const std::mt19937_64& rng) {
  std::ostringstream out;
  out.imbue(std::locale::classic());
  out << rng;
  return out.str();
}

absl::Status ParseRng(absl::string_view text, std::mt19937_64* rng) {
  std::istringstream in{std::string(text)};
  in.imbue(std::locale::classic());
  in >> *rng;
  if (in.fail() || !(in >> std::ws).eof()) {
    return absl::DataLossError("the random generator's state is corrupt");
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status TdAgent::SaveState(std::string* out) const {
  if (out == nullptr) return absl::InvalidArgumentError("TdAgent::SaveState: out must not be null");
  // The size is known before anything is written, so that the weights are encoded once into a
  // string of its final size: the checkpoint then takes the weights' bytes once more, no more.
  const std::string rng = RngText(rng_);
  std::string planning;
  SavePlanningState(&planning);
  const size_t size = kCheckpointHeader + 4 * 8 + (8 + rng.size()) + (8 + q_->SavedWeightsSize()) +
                      (8 + planning.size()) + kChecksumSize;
  std::string bytes;
  bytes.reserve(size);
  bytes.append(kCheckpointMagic.data(), kCheckpointMagic.size());
  CheckpointWriter writer(&bytes);
  writer.PutU32(kCheckpointVersion);
  writer.PutU64(size);
  for (int64_t counter : {counters_.trials, counters_.real_updates, counters_.model_updates,
                          counters_.model_discarded}) {
    writer.PutI64(counter);
  }
  writer.PutBytes(rng);
  writer.PutU64(q_->SavedWeightsSize());  // PutBytes' length, the bytes written in place
  q_->SaveWeights(&bytes);
  writer.PutBytes(planning);
  writer.PutU64(Fingerprint64(bytes));
  assert(bytes.size() == size);
  *out = std::move(bytes);
  return absl::OkStatus();
}

absl::Status TdAgent::RestoreState(absl::string_view bytes) {
  if (bytes.size() < kCheckpointHeader + kChecksumSize ||
      bytes.substr(0, kCheckpointMagic.size()) != kCheckpointMagic) {
    return absl::DataLossError(
        absl::StrCat("the ", bytes.size(), " bytes are not an agent checkpoint (no header)"));
  }
  CheckpointReader header(
      bytes.substr(kCheckpointMagic.size(), kCheckpointHeader - kCheckpointMagic.size()));
  uint32_t version = 0;
  uint64_t size = 0;
  if (absl::Status s = header.ReadU32("TdAgent checkpoint version", &version); !s.ok()) return s;
  if (absl::Status s = header.ReadU64("TdAgent checkpoint size", &size); !s.ok()) return s;
  if (size != bytes.size()) {
    return absl::DataLossError(absl::StrCat("the checkpoint has ", bytes.size(),
                                            " bytes, its header says ", size,
                                            " (truncated or damaged)"));
  }
  const absl::string_view sealed = bytes.substr(0, bytes.size() - kChecksumSize);
  uint64_t checksum = 0;
  CheckpointReader trailer(bytes.substr(sealed.size()));
  if (absl::Status s = trailer.ReadU64("TdAgent checkpoint checksum", &checksum); !s.ok()) {
    return s;
  }
  if (checksum != Fingerprint64(sealed)) {
    return absl::DataLossError("checksum mismatch, the checkpoint is damaged");
  }
  if (version != kCheckpointVersion) {
    return absl::InvalidArgumentError(absl::StrCat("the checkpoint has format version ", version,
                                                   "; this build reads version ",
                                                   kCheckpointVersion));
  }

  // Everything is parsed and checked into temporaries before the agent changes.
  CheckpointReader in(sealed.substr(kCheckpointHeader));
  AgentCounters counters;
  const struct {
    const char* field;
    int64_t* value;
  } counter_fields[] = {
      {"TdAgent checkpoint counters.trials", &counters.trials},
      {"TdAgent checkpoint counters.real_updates", &counters.real_updates},
      {"TdAgent checkpoint counters.model_updates", &counters.model_updates},
      {"TdAgent checkpoint counters.model_discarded", &counters.model_discarded},
  };
  for (const auto& counter : counter_fields) {
    if (absl::Status s = in.ReadI64(counter.field, counter.value); !s.ok()) return s;
    if (*counter.value < 0 || static_cast<uint64_t>(*counter.value) > kMaxCheckpointCount) {
      return absl::DataLossError(
          absl::StrCat("", counter.field, " must be in [0, 2^62), got ", *counter.value));
    }
  }
  absl::string_view rng_text, weights, planning;
  if (absl::Status s = in.ReadBytes("TdAgent checkpoint random generator", &rng_text); !s.ok()) {
    return s;
  }
  if (absl::Status s = in.ReadBytes("TdAgent checkpoint value function", &weights); !s.ok()) {
    return s;
  }
  if (absl::Status s = in.ReadBytes("TdAgent checkpoint planning state", &planning); !s.ok()) {
    return s;
  }
  if (absl::Status s = in.ExpectEnd("the planning state"); !s.ok()) return s;
  std::mt19937_64 rng;
  if (absl::Status s = ParseRng(rng_text, &rng); !s.ok()) return s;
  absl::StatusOr<absl::AnyInvocable<void()>> install_planning = ParsePlanningState(planning);
  if (!install_planning.ok()) return install_planning.status();
  // The last step that can fail; it leaves the value function unchanged when it does.
  if (absl::Status s = q_->RestoreWeights(weights); !s.ok()) return s;
  counters_ = counters;
  rng_ = rng;
  if (*install_planning) (*install_planning)();
  return absl::OkStatus();
}

void TdAgent::SavePlanningState(std::string* out) const {}

absl::StatusOr<absl::AnyInvocable<void()>> TdAgent::ParsePlanningState(absl::string_view bytes) {
  if (!bytes.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the checkpoint holds ", bytes.size(),
        " bytes of planning state that this agent does not keep (saved by another kind of agent)"));
  }
  return absl::AnyInvocable<void()>();  // nothing to install
}

}  // namespace dynamem
