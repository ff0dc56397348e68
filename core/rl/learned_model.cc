#include "core/rl/learned_model.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <utility>

#include "absl/hash/hash.h"
#include "absl/strings/str_cat.h"
#include "core/memory/neighbor.h"
#include "core/util/validate.h"

namespace dynamem {
namespace {

// Per-thread scratch of the const queries: no heap allocation once warm, and concurrent queries
// from several threads do not share it.
struct Scratch {
  std::vector<double> query;
  Prediction prediction;
  Prediction reward;
  std::vector<Neighbor> neighbors;
};

Scratch& ThreadScratch() {
  thread_local Scratch scratch;
  return scratch;
}

bool AllFinite(absl::Span<const double> values) {
  return std::all_of(values.begin(), values.end(), [](double x) { return std::isfinite(x); });
}

}  // namespace

absl::StatusOr<std::unique_ptr<LearnedModel>> LearnedModel::Create(
    const Task& task, const LearnedModelOptions& options) {
  const int d = task.state_dim();
  if (!options.interval_limit.empty() && static_cast<int>(options.interval_limit.size()) != d) {
    return absl::InvalidArgumentError(
        absl::StrCat("LearnedModelOptions.interval_limit: has ", options.interval_limit.size(),
                     " entries, expected 0 or the task's state_dim ", d));
  }
  for (size_t i = 0; i < options.interval_limit.size(); ++i) {
    if (!(options.interval_limit[i] >= 0.0)) {
      return absl::InvalidArgumentError(absl::StrCat("LearnedModelOptions.interval_limit[", i,
                                                     "]: must be >= 0, got ",
                                                     options.interval_limit[i]));
    }
  }
  if (!(options.termination_interval_limit >= 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("LearnedModelOptions.termination_interval_limit: must be >= 0, got ",
                     options.termination_interval_limit));
  }
  if (!(options.reward_interval_limit >= 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("LearnedModelOptions.reward_interval_limit: must be >= 0, got ",
                     options.reward_interval_limit));
  }
  TransitionModelOptions t;
  t.state_dim = d;
  t.action_dim = task.action_dim();
  t.norm = options.norm;
  t.state_scales = options.state_scales;
  t.action_scales = options.action_scales;
  const StateSpace& space = task.state_space();
  if (!space.periodic.empty()) {
    t.state_periods.assign(d, 0.0);
    for (int i = 0; i < d; ++i) {
      if (space.is_periodic(i)) t.state_periods[i] = space.upper[i] - space.lower[i];
    }
  }
  t.capacity = options.capacity;
  t.search = options.search;
  t.lead_ins = options.lead_ins;
  t.forward.k = options.k;
  t.forward.confidence = options.confidence;
  if (!options.interval_limit.empty() || std::isfinite(options.reward_interval_limit)) {
    t.forward.interval_limit = options.interval_limit.empty()
                                   ? std::vector<double>(d, std::numeric_limits<double>::infinity())
                                   : options.interval_limit;
    t.forward.interval_limit.push_back(options.reward_interval_limit);
  }
  // The lead-in model takes the forward model's state limits (TransitionModelOptions::inverse).
  t.inverse.k = options.k;
  t.inverse.confidence = options.confidence;
  for (LlrOptions* llr : {&t.forward, &t.inverse}) {
    llr->reject_outliers = options.reject_outliers;
    llr->outlier_threshold = options.outlier_threshold;
  }
  absl::StatusOr<std::unique_ptr<TransitionModel>> transitions = TransitionModel::Create(t);
  if (!transitions.ok()) {
    return absl::Status(transitions.status().code(),
                        absl::StrCat("LearnedModelOptions: ", transitions.status().message()));
  }
  return std::unique_ptr<LearnedModel>(new LearnedModel(task, options, *std::move(transitions)));
}

LearnedModel::LearnedModel(const Task& task, const LearnedModelOptions& options,
                           std::unique_ptr<TransitionModel> transitions)
    : task_(&task),
      options_(options),
      transitions_(std::move(transitions)),
      stored_(0, KeyHash{this}, KeyEq{this}),
      termination_t_(options.confidence, std::max(1, options.k)) {}

struct LearnedModel::Candidate {
  uint64_t hash;
  absl::Span<const double> state;
  int action;
  double reward;
  absl::Span<const double> next_state;
};

uint64_t LearnedModel::HashOf(absl::Span<const double> state, int action, double reward,
                              absl::Span<const double> next_state) {
  // absl hashes 0.0 and -0.0 alike, as == has them equal.
  return absl::HashOf(state, action, reward, next_state);
}

size_t LearnedModel::KeyHash::operator()(SampleId id) const { return model->stored_key(id).hash; }

size_t LearnedModel::KeyHash::operator()(const Candidate& c) const { return c.hash; }

bool LearnedModel::KeyEq::operator()(SampleId id, const Candidate& c) const {
  const StoredKey& key = model->stored_key(id);
  if (key.hash != c.hash || key.action != c.action) return false;
  const Memory& forward = model->transitions_->forward_memory();
  const absl::Span<const double> input = forward.input(id);    // [s, u]
  const absl::Span<const double> output = forward.output(id);  // [s', r]
  const size_t d = c.state.size();
  return std::equal(c.state.begin(), c.state.end(), input.begin()) &&
         std::equal(c.next_state.begin(), c.next_state.end(), output.begin()) &&
         c.reward == output[d];
}

absl::Status LearnedModel::CheckAction(int action) const {
  if (action >= 0 && action < task_->num_actions()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat("LearnedModel: action must be in [0, ",
                                                 task_->num_actions(), "), got ", action));
}

void LearnedModel::Query(absl::Span<const double> state, int action,
                         std::vector<double>* query) const {
  const absl::Span<const double> input = task_->action(action);
  query->assign(state.begin(), state.end());
  query->insert(query->end(), input.begin(), input.end());
}

absl::Status LearnedModel::Observe(absl::Span<const double> state, int action, double reward,
                                   absl::Span<const double> next_state, Termination termination) {
  if (absl::Status s = CheckAction(action); !s.ok()) return s;
  const size_t d = static_cast<size_t>(task_->state_dim());
  if (std::isfinite(reward)) {
    reward_min_ = std::min(reward_min_, reward);
    reward_max_ = std::max(reward_max_, reward);
  }
  const uint64_t hash = HashOf(state, action, reward, next_state);
  if (state.size() == d && next_state.size() == d &&
      stored_.contains(Candidate{hash, state, action, reward, next_state})) {
    ++repeats_;
    return absl::OkStatus();
  }
  evicted_.clear();
  absl::StatusOr<SampleId> id =
      transitions_->AddTransition(state, task_->action(action), reward, next_state, &evicted_);
  if (!id.ok()) {
    return absl::Status(id.status().code(),
                        absl::StrCat("LearnedModel::Observe: ", id.status().message()));
  }
  for (SampleId gone : evicted_) {
    assert(gone == first_stored_id_);
    stored_.erase(gone);  // before its key goes: the set hashes it through stored_keys_
    stored_keys_.pop_front();
    ++first_stored_id_;
  }
  assert(*id == first_stored_id_ + stored_keys_.size());
  stored_keys_.push_back({hash, action, termination.terminal,
                          termination.terminal ? termination.ending : Ending::kUnsaid});
  stored_.insert(*id);
  return absl::OkStatus();
}

absl::StatusOr<ModelAnswer> LearnedModel::Predict(absl::Span<const double> state, int action,
                                                  absl::Span<double> next_state) const {
  if (absl::Status s = CheckAction(action); !s.ok()) return s;
  const int d = task_->state_dim();
  if (absl::Status s = CheckFiniteVector(state, d, "LearnedModel::Predict state"); !s.ok()) {
    return s;
  }
  if (static_cast<int>(next_state.size()) != d) {
    return absl::InvalidArgumentError(absl::StrCat("LearnedModel::Predict next_state: needs ", d,
                                                   " entries, got ", next_state.size()));
  }
  Scratch& scratch = ThreadScratch();
  Query(state, action, &scratch.query);
  if (absl::Status s = transitions_->forward_model().Predict(scratch.query, &scratch.prediction);
      !s.ok()) {
    return s;
  }
  ModelAnswer answer;
  const std::vector<double>& mean = scratch.prediction.mean;
  // Without interval limits a fit over huge (finite) samples can overflow: such an answer is no
  // answer, else its states would reach the value function.
  if (!scratch.prediction.accepted() || !AllFinite(absl::MakeConstSpan(mean).first(d + 1))) {
    return answer;
  }
  std::copy(mean.begin(), mean.begin() + d, next_state.begin());
  const bool task_terminal = task_->IsTerminal(next_state);
  const double share = task_terminal ? 0.0 : TerminationShare(scratch.prediction.neighbors);
  if (TerminationInterval(share, scratch.prediction.neighbors.size()) >
      options_.termination_interval_limit) {
    return answer;
  }
  answer.accepted = true;
  answer.termination_probability = task_terminal ? 1.0 : share;
  answer.terminal = task_terminal || share > 0.5;
  answer.reward = options_.known_reward
                      ? KnownReward(state, action, next_state, scratch.prediction.neighbors, share)
                      : Clamped(mean[d]);
  return answer;
}

double LearnedModel::KnownReward(absl::Span<const double> state, int action,
                                 absl::Span<const double> next_state,
                                 absl::Span<const SampleId> neighbors, double share) const {
  const double known = task_->Reward(state, action, next_state);
  if (share == 0.0) return known;
  // The task's reward of a step that goes on, and the terminal neighbours' own rewards for the
  // share that ends: the task cannot tell which failure the model predicts.
  const Memory& forward = transitions_->forward_memory();
  const size_t d = static_cast<size_t>(task_->state_dim());
  double sum = 0.0;
  int terminal = 0;
  for (SampleId id : neighbors) {
    const StoredKey& key = stored_key(id);
    if (!key.terminal) continue;
    sum += task_->EndingReward(key.ending).value_or(forward.output(id)[d]);
    ++terminal;
  }
  return (1.0 - share) * known + share * (sum / terminal);
}

double LearnedModel::Clamped(double reward) const {
  if (!options_.clamp_reward || !(reward_min_ <= reward_max_)) return reward;
  return std::clamp(reward, reward_min_, reward_max_);
}

double LearnedModel::TerminationShare(absl::Span<const SampleId> neighbors) const {
  if (!options_.learn_termination || neighbors.empty()) return 0.0;
  int terminal = 0;
  for (SampleId id : neighbors) terminal += stored_key(id).terminal ? 1 : 0;
  return static_cast<double>(terminal) / static_cast<double>(neighbors.size());
}

void LearnedModel::LimitTermination(double interval, Prediction* prediction) const {
  if (prediction->verdict != Verdict::kAccepted ||
      interval <= options_.termination_interval_limit) {
    return;
  }
  prediction->verdict = Verdict::kIntervalTooWide;
  prediction->failed_output = TerminationOutput(task_->state_dim());
}

double LearnedModel::TerminationInterval(double share, size_t n) const {
  if (!(share > 0.0 && share < 1.0) || n < 2) return 0.0;
  const int dof = static_cast<int>(n) - 1;
  return termination_t_.Quantile(std::min(dof, termination_t_.max_dof())) *
         std::sqrt(share * (1.0 - share) / dof);
}

double LearnedModel::EndingShare(absl::Span<const SampleId> neighbors, Ending ending) const {
  if (!options_.learn_termination || neighbors.empty()) return 0.0;
  int count = 0;
  for (SampleId id : neighbors) {
    const StoredKey& key = stored_key(id);
    count += key.terminal && key.ending == ending ? 1 : 0;
  }
  return static_cast<double>(count) / static_cast<double>(neighbors.size());
}

bool LearnedModel::SampleVisitedState(std::mt19937_64& rng, absl::Span<double> state) const {
  if (stored_keys_.empty()) return false;
  const SampleId id =
      first_stored_id_ + std::uniform_int_distribution<SampleId>(
                             0, static_cast<SampleId>(stored_keys_.size()) - 1)(rng);
  const absl::Span<const double> input = transitions_->forward_memory().input(id);
  std::copy(input.begin(), input.begin() + state.size(), state.begin());
  return true;
}

absl::StatusOr<bool> LearnedModel::LeadInReward(absl::Span<const double> lead_in, int action,
                                                absl::Span<const SampleId> neighbors,
                                                double* reward, double* interval) const {
  Scratch& scratch = ThreadScratch();
  const Memory& forward_memory = transitions_->forward_memory();
  scratch.neighbors.clear();
  for (SampleId id : neighbors) {
    scratch.neighbors.push_back(
        Neighbor{id, 0.0, forward_memory.input(id).data(), forward_memory.output(id).data()});
  }
  Query(lead_in, action, &scratch.query);
  if (absl::Status s = transitions_->forward_model().PredictFromNeighbors(
          scratch.query, scratch.neighbors, &scratch.reward);
      !s.ok()) {
    return s;
  }
  const int d = task_->state_dim();
  const Prediction& forward = scratch.reward;
  if (forward.verdict == Verdict::kNoAnswer || !std::isfinite(forward.mean[d])) return false;
  *reward = Clamped(forward.mean[d]);
  *interval = forward.interval[d];
  return true;
}

absl::Status LearnedModel::LeadIns(absl::Span<const double> target,
                                   std::vector<ModelLeadIn>* lead_ins) const {
  if (absl::Status s = transitions_->CheckLeadIns("LearnedModel::LeadIns"); !s.ok()) return s;
  const int d = task_->state_dim();
  if (absl::Status s = CheckFiniteVector(target, d, "LearnedModel::LeadIns target"); !s.ok()) {
    return s;
  }
  Scratch& scratch = ThreadScratch();
  // Algorithm 5 directly on the inverse LLR model rather than TransitionModel::LeadIns, which
  // allocates its answer: this runs N_m times per real step.
  lead_ins->resize(task_->num_actions());
  for (int a = 0; a < task_->num_actions(); ++a) {
    ModelLeadIn& lead_in = (*lead_ins)[a];
    lead_in.action = a;
    lead_in.accepted = false;
    lead_in.reward = 0.0;
    lead_in.termination_probability = 0.0;
    Query(target, a, &scratch.query);
    if (absl::Status s = transitions_->inverse_model().Predict(scratch.query, &scratch.prediction);
        !s.ok()) {
      return s;
    }
    if (!scratch.prediction.accepted() || !AllFinite(scratch.prediction.mean)) {
      lead_in.state.clear();
      continue;
    }
    lead_in.state.assign(scratch.prediction.mean.begin(), scratch.prediction.mean.end());
    lead_in.termination_probability = TerminationShare(scratch.prediction.neighbors);
    if (TerminationInterval(lead_in.termination_probability, scratch.prediction.neighbors.size()) >
        options_.termination_interval_limit) {
      continue;
    }
    if (options_.known_reward) {
      lead_in.reward = KnownReward(lead_in.state, a, target, scratch.prediction.neighbors,
                                   lead_in.termination_probability);
      lead_in.accepted = true;
      continue;
    }
    double interval = 0.0;
    absl::StatusOr<bool> answered =
        LeadInReward(lead_in.state, a, scratch.prediction.neighbors, &lead_in.reward, &interval);
    if (!answered.ok()) return answered.status();
    lead_in.accepted = *answered && interval <= options_.reward_interval_limit;
  }
  return absl::OkStatus();
}

absl::StatusOr<ForwardAnswer> LearnedModel::Describe(absl::Span<const double> state,
                                                     int action) const {
  if (absl::Status s = CheckAction(action); !s.ok()) return s;
  const int d = task_->state_dim();
  if (absl::Status s = CheckFiniteVector(state, d, "LearnedModel::Describe state"); !s.ok()) {
    return s;
  }
  std::vector<double> query;
  Query(state, action, &query);
  ForwardAnswer answer;
  if (absl::Status s = transitions_->forward_model().Predict(query, &answer.prediction); !s.ok()) {
    return s;
  }
  const Prediction& p = answer.prediction;
  if (p.verdict == Verdict::kNoAnswer) return answer;
  const absl::Span<const double> next_state = absl::MakeConstSpan(p.mean).first(d);
  const bool task_terminal = task_->IsTerminal(next_state);
  const double share = task_terminal ? 0.0 : TerminationShare(p.neighbors);
  answer.termination_probability = task_terminal ? 1.0 : share;
  answer.termination_interval = TerminationInterval(share, p.neighbors.size());
  LimitTermination(answer.termination_interval, &answer.prediction);
  answer.goal_share = EndingShare(p.neighbors, Ending::kGoal);
  answer.failure_share = EndingShare(p.neighbors, Ending::kFailure);
  answer.reward = options_.known_reward ? KnownReward(state, action, next_state, p.neighbors, share)
                                        : Clamped(p.mean[d]);
  return answer;
}

absl::StatusOr<std::vector<LeadInAnswer>> LearnedModel::DescribeLeadIns(
    absl::Span<const double> target) const {
  if (absl::Status s = transitions_->CheckLeadIns("LearnedModel::DescribeLeadIns"); !s.ok()) {
    return s;
  }
  const int d = task_->state_dim();
  if (absl::Status s = CheckFiniteVector(target, d, "LearnedModel::DescribeLeadIns target");
      !s.ok()) {
    return s;
  }
  std::vector<LeadInAnswer> answers(task_->num_actions());
  std::vector<double> query;
  for (int a = 0; a < task_->num_actions(); ++a) {
    LeadInAnswer& answer = answers[a];
    answer.action = a;
    Query(target, a, &query);
    if (absl::Status s = transitions_->inverse_model().Predict(query, &answer.state); !s.ok()) {
      return s;
    }
    if (answer.state.verdict == Verdict::kNoAnswer) continue;
    const bool task_terminal = task_->IsTerminal(target);
    const double share = task_terminal ? 0.0 : TerminationShare(answer.state.neighbors);
    answer.termination_probability = task_terminal ? 1.0 : share;
    answer.termination_interval = TerminationInterval(share, answer.state.neighbors.size());
    LimitTermination(answer.termination_interval, &answer.state);
    answer.goal_share = EndingShare(answer.state.neighbors, Ending::kGoal);
    answer.failure_share = EndingShare(answer.state.neighbors, Ending::kFailure);
    if (options_.known_reward) {
      answer.reward = KnownReward(answer.state.mean, a, target, answer.state.neighbors, share);
      answer.reward_answered = true;
      continue;
    }
    absl::StatusOr<bool> answered = LeadInReward(answer.state.mean, a, answer.state.neighbors,
                                                 &answer.reward, &answer.reward_interval);
    if (!answered.ok()) return answered.status();
    answer.reward_answered = *answered;
  }
  return answers;
}

}  // namespace dynamem
