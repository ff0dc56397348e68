// `dynamem lab pendulum-probe`: how accurate the model answers are that Dyna, prioritized
// sweeping and Look-Ahead Dyna learn from on the pendulum, checked against the exact dynamics
// while the agents learn (docs/results-learning.md). A Model decorator (ProbeModel) stands
// between the agent and its model and checks every accepted answer: a forward answer
// (s, a) -> s-hat' against s' = f(s, a); a lead-in s-bar of a target s against f(s-bar, a), which
// should be s. It records the state error, the share of the 20 tilings in which the model's and
// the true state lie in different tiles, and the error of the TD target formed from the answer,
// r + gamma V(.) with V = max_b Q(., b) at the time of the query: the error an update passes on
// (before alpha), comparable between the agents. For prioritized sweeping it also records which
// pairs the queue pops. The decorator changes no answer, so a run is the same run as in
// `dynamem lab pendulum` (same seeds). Runs on --jobs threads, one agent each.
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <iostream>
#include <memory>
#include <mutex>
#include <random>
#include <thread>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/hash/hash.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli/flag_parser.h"
#include "client/lab/lab_commands.h"
#include "client/lab/pendulum_grid.h"
#include "core/rl/dyna_agent.h"
#include "core/rl/environment.h"
#include "core/rl/exact_model.h"
#include "core/rl/learned_model.h"
#include "core/rl/look_ahead_dyna_agent.h"
#include "core/rl/prioritized_sweeping_agent.h"
#include "core/rl/runner.h"
#include "core/rl/tile_coded_q.h"
#include "core/sim/pendulum.h"
#include "core/util/angle.h"

namespace dynamem {
namespace {

// What a probed answer is: a lead-in; a forward answer at the state the system is in (LA Dyna's
// s-hat'); any other forward answer (Dyna's random states, LA Dyna's look-aheads from s-hat').
enum Kind { kLeadIn = 0, kForwardAtCurrent = 1, kForward = 2, kNumKinds = 3 };
constexpr const char* kKindNames[] = {"lead-in", "forward, at the current state", "forward"};

constexpr int kNumPhases = 3;
constexpr const char* kPhaseNames[] = {"trials 1-100", "trials 101-500", "trials 501-"};
int PhaseOf(int trial) { return trial < 100 ? 0 : (trial < 500 ? 1 : 2); }

struct Tally {
  int64_t asked = 0;
  int64_t accepted = 0;
  // Sums over the accepted answers: |error| of the next state, of a lead-in state against the
  // exact predecessor f^-1(s, a), of the reward; the share of tilings that differ.
  double theta_error = 0, omega_error = 0;
  double lead_theta_error = 0, lead_omega_error = 0;
  double reward_error = 0;
  double tilings_differ = 0;
  int64_t any_tiling_differs = 0;
  std::vector<float> target_error;
  // Prioritized sweeping: pops (LeadIns calls), pops of the real pair queued in the same step,
  // pops of a state in a cell of the density grid that the system never visited, and the age of
  // the popped pair in real steps since it was queued.
  int64_t pops = 0, pops_of_real_pair = 0, pops_off_data = 0;
  std::vector<float> pop_age;

  void Add(const Tally& o) {
    asked += o.asked;
    accepted += o.accepted;
    theta_error += o.theta_error;
    omega_error += o.omega_error;
    lead_theta_error += o.lead_theta_error;
    lead_omega_error += o.lead_omega_error;
    reward_error += o.reward_error;
    tilings_differ += o.tilings_differ;
    any_tiling_differs += o.any_tiling_differs;
    target_error.insert(target_error.end(), o.target_error.begin(), o.target_error.end());
    pops += o.pops;
    pops_of_real_pair += o.pops_of_real_pair;
    pops_off_data += o.pops_off_data;
    pop_age.insert(pop_age.end(), o.pop_age.begin(), o.pop_age.end());
  }
};

using Tallies = std::array<std::array<Tally, kNumKinds>, kNumPhases>;

// Passes every call to the model it owns and checks the answers (see the file comment). Reads
// the agent's value function through `q` (set once the agent exists). One per run.
class ProbeModel final : public Model {
 public:
  ProbeModel(std::unique_ptr<Model> inner, const PendulumDynamics& dynamics,
             const PendulumTask& task, double gamma)
      : inner_(std::move(inner)),
        dynamics_(&dynamics),
        task_(&task),
        gamma_(gamma),
        values_(task.num_actions()) {}

  void set_q(const QFunction* q) { q_ = q; }
  void set_trial(int trial) { phase_ = PhaseOf(trial); }
  const Tallies& tallies() const { return tallies_; }

  absl::Status Observe(absl::Span<const double> state, int action, double reward,
                       absl::Span<const double> next_state, Termination termination) override {
    ++step_;
    last_state_ = {state[0], state[1]};
    last_next_state_ = {next_state[0], next_state[1]};
    queued_at_[last_state_] = step_;
    visited_[grid_.CellOf(state[0], state[1])] = true;
    visited_[grid_.CellOf(next_state[0], next_state[1])] = true;
    return inner_->Observe(state, action, reward, next_state, termination);
  }

  absl::StatusOr<ModelAnswer> Predict(absl::Span<const double> state, int action,
                                      absl::Span<double> next_state) const override {
    absl::StatusOr<ModelAnswer> answer = inner_->Predict(state, action, next_state);
    if (!answer.ok()) return answer;
    const bool at_current = step_ > 0 && Pair(state) == last_next_state_;
    Tally& t = tallies_[phase_][at_current ? kForwardAtCurrent : kForward];
    ++t.asked;
    if (!answer->accepted) return answer;
    ++t.accepted;
    std::array<double, 2> truth;
    if (absl::Status s = dynamics_->Step(state, task_->action(action), absl::MakeSpan(truth));
        !s.ok()) {
      return s;
    }
    Record(t, state, action, answer->reward, Pair(next_state), truth);
    return answer;
  }

  bool answers_lead_ins() const override { return inner_->answers_lead_ins(); }
  absl::Status LeadIns(absl::Span<const double> target,
                       std::vector<ModelLeadIn>* lead_ins) const override {
    if (absl::Status s = inner_->LeadIns(target, lead_ins); !s.ok()) return s;
    Tally& t = tallies_[phase_][kLeadIn];
    ++t.pops;
    t.pops_of_real_pair += Pair(target) == last_state_;
    t.pops_off_data += !visited_[grid_.CellOf(target[0], target[1])];
    if (auto it = queued_at_.find(Pair(target)); it != queued_at_.end()) {
      t.pop_age.push_back(static_cast<float>(step_ - it->second));
    }
    for (const ModelLeadIn& lead_in : *lead_ins) {
      ++t.asked;
      if (!lead_in.accepted) continue;
      ++t.accepted;
      const absl::Span<const double> input = task_->action(lead_in.action);
      std::array<double, 2> truth, predecessor;
      if (absl::Status s = dynamics_->Step(lead_in.state, input, absl::MakeSpan(truth)); !s.ok()) {
        return s;
      }
      if (absl::Status s = dynamics_->StepBackward(target, input, absl::MakeSpan(predecessor));
          !s.ok()) {
        return s;
      }
      t.lead_theta_error += std::abs(WrapAngle(lead_in.state[0] - predecessor[0]));
      t.lead_omega_error += std::abs(lead_in.state[1] - predecessor[1]);
      Record(t, lead_in.state, lead_in.action, lead_in.reward, Pair(target), truth);
      queued_at_[Pair(lead_in.state)] = step_;
    }
    return absl::OkStatus();
  }

 private:
  static std::array<double, 2> Pair(absl::Span<const double> s) { return {s[0], s[1]}; }

  double V(absl::Span<const double> state) const {
    q_->Encode(state, &features_);
    q_->Values(features_, absl::MakeSpan(values_));
    return *std::max_element(values_.begin(), values_.end());
  }

  // The agent takes (state, action) to `model_next` with `reward`; it leads to `truth`.
  void Record(Tally& t, absl::Span<const double> state, int action, double reward,
              const std::array<double, 2>& model_next, const std::array<double, 2>& truth) const {
    t.theta_error += std::abs(WrapAngle(model_next[0] - truth[0]));
    t.omega_error += std::abs(model_next[1] - truth[1]);
    q_->Encode(model_next, &model_features_);
    q_->Encode(truth, &features_);  // one feature per tiling, in tiling order
    int differ = 0;
    for (size_t i = 0; i < features_.size(); ++i) differ += features_[i] != model_features_[i];
    t.tilings_differ += static_cast<double>(differ) / features_.size();
    t.any_tiling_differs += differ > 0;
    const double true_reward = task_->Reward(state, action, truth);
    t.reward_error += std::abs(reward - true_reward);
    const double model_target =
        reward + (task_->IsTerminal(model_next) ? 0.0 : gamma_ * V(model_next));
    const double true_target = true_reward + (task_->IsTerminal(truth) ? 0.0 : gamma_ * V(truth));
    t.target_error.push_back(static_cast<float>(std::abs(model_target - true_target)));
  }

  struct PairHash {
    size_t operator()(const std::array<double, 2>& p) const { return absl::HashOf(p[0], p[1]); }
  };

  std::unique_ptr<Model> inner_;
  const PendulumDynamics* dynamics_;  // borrowed
  const PendulumTask* task_;          // borrowed
  double gamma_;
  const QFunction* q_ = nullptr;  // borrowed from the agent
  int phase_ = 0;
  int64_t step_ = 0;  // real transitions observed
  std::array<double, 2> last_state_{NAN, NAN};
  std::array<double, 2> last_next_state_{NAN, NAN};
  const StateGrid grid_{60, 60};
  std::vector<bool> visited_ = std::vector<bool>(grid_.size(), false);
  // The real step at which a state was last queued (real pairs and accepted lead-ins).
  mutable absl::flat_hash_map<std::array<double, 2>, int64_t, PairHash> queued_at_;
  mutable Tallies tallies_;
  mutable Features features_, model_features_;
  mutable std::vector<double> values_;
};

// The LLR model's lead-ins replaced by exact ones, to separate a lead-in's accuracy from where
// lead-ins are accepted: each lead-in is f^-1(s, a) with the task's reward, accepted only where
// f(f^-1(s, a), a) = s (StepBackward is not exact where Step clips omega, so near the velocity
// bound an exact predecessor may not exist) and, with `where_llr`, only where the LLR model
// accepts its own lead-in. Forward answers are the LLR model's.
class ExactLeadInModel final : public Model {
 public:
  ExactLeadInModel(std::unique_ptr<LearnedModel> llr, ExactModel exact, bool where_llr)
      : llr_(std::move(llr)), exact_(std::move(exact)), where_llr_(where_llr) {}

  absl::Status Observe(absl::Span<const double> state, int action, double reward,
                       absl::Span<const double> next_state, Termination termination) override {
    return llr_->Observe(state, action, reward, next_state, termination);
  }
  absl::StatusOr<ModelAnswer> Predict(absl::Span<const double> state, int action,
                                      absl::Span<double> next_state) const override {
    return llr_->Predict(state, action, next_state);
  }
  absl::Status LeadIns(absl::Span<const double> target,
                       std::vector<ModelLeadIn>* lead_ins) const override {
    if (absl::Status s = exact_.LeadIns(target, lead_ins); !s.ok()) return s;
    if (!where_llr_) return absl::OkStatus();
    std::vector<ModelLeadIn> llr;
    if (absl::Status s = llr_->LeadIns(target, &llr); !s.ok()) return s;
    for (size_t a = 0; a < lead_ins->size(); ++a) (*lead_ins)[a].accepted &= llr[a].accepted;
    return absl::OkStatus();
  }

 private:
  std::unique_ptr<LearnedModel> llr_;
  ExactModel exact_;
  bool where_llr_;
};

struct ProbeOptions {
  std::string algo = "ps";
  std::string model = "llr";
  std::string limit = "tile";
  int runs = 30;
  int trials = 1000;
  uint64_t seed = 1;
  int planning = 3;
  int jobs = 1;
  PrioritizedSweepingOptions ps;
};

struct ProbeRun {
  PendulumRun run;  // the trial records; no density
  Tallies tallies;
};

absl::StatusOr<std::unique_ptr<Model>> MakeModel(const ProbeOptions& options,
                                                 const PendulumDynamics& dynamics,
                                                 const PendulumTask& task) {
  if (options.model == "exact") {
    absl::StatusOr<ExactModel> exact = ExactModel::Create(dynamics, task);
    if (!exact.ok()) return exact.status();
    return std::make_unique<ExactModel>(*std::move(exact));
  }
  absl::StatusOr<IntervalLimit> limit = ParseIntervalLimit(options.limit);
  if (!limit.ok()) return limit.status();
  LearnedModelOptions model_options;
  model_options.interval_limit = *IntervalLimitValues(*limit, task.state_dim());
  absl::StatusOr<std::unique_ptr<LearnedModel>> learned = LearnedModel::Create(task, model_options);
  if (!learned.ok()) return learned.status();
  if (options.model == "llr") return std::unique_ptr<Model>(*std::move(learned));
  if (options.model == "exact-lead-ins" || options.model == "exact-lead-ins-where-llr") {
    absl::StatusOr<ExactModel> exact = ExactModel::Create(dynamics, task);
    if (!exact.ok()) return exact.status();
    return std::make_unique<ExactLeadInModel>(*std::move(learned), *std::move(exact),
                                              options.model == "exact-lead-ins-where-llr");
  }
  return absl::InvalidArgumentError(
      absl::StrCat("--model must be llr, exact, exact-lead-ins or exact-lead-ins-where-llr; got '",
                   options.model, "'"));
}

// Run `run` as RunOne in pendulum_grid.cc builds it (the same seeds and agent options).
absl::Status RunOne(const ProbeOptions& options, const PendulumDynamics& dynamics,
                    const PendulumTask& task, int run, ProbeRun* out) {
  const uint64_t seed = PendulumRunSeed(options.seed, run);
  TileCodedQOptions q_options;
  q_options.seed = seed;
  absl::StatusOr<std::unique_ptr<LinearQFunction>> q = MakeTileCodedQ(task, q_options);
  if (!q.ok()) return q.status();
  TdAgentOptions td;
  td.seed = seed + 2;
  td.planning.max_transitions = options.planning;
  absl::StatusOr<std::unique_ptr<Model>> inner = MakeModel(options, dynamics, task);
  if (!inner.ok()) return inner.status();
  auto owned = std::make_unique<ProbeModel>(*std::move(inner), dynamics, task, td.gamma);
  ProbeModel* probe = owned.get();
  absl::StatusOr<std::unique_ptr<ModelBasedAgent>> agent;
  if (options.algo == "dyna") {
    agent = DynaAgent::Create(td, *std::move(q), std::move(owned), task);
  } else if (options.algo == "ps") {
    agent = PrioritizedSweepingAgent::Create(td, options.ps, *std::move(q), std::move(owned), task);
  } else if (options.algo == "ladyna") {
    agent = LookAheadDynaAgent::Create(td, *std::move(q), std::move(owned), task);
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("--algo must be dyna, ps or ladyna; got '", options.algo, "'"));
  }
  if (!agent.ok()) return agent.status();
  probe->set_q(&(*agent)->q_function());
  absl::StatusOr<SimulatedEnvironment> environment = SimulatedEnvironment::Create(dynamics, task);
  if (!environment.ok()) return environment.status();
  std::mt19937_64 rng(seed);
  for (int t = 0; t < options.trials; ++t) {
    probe->set_trial(t);
    absl::StatusOr<TrialRecord> record = RunTrial(*environment, **agent, rng);
    if (!record.ok()) return record.status();
    out->run.trials.push_back(*record);
  }
  out->tallies = probe->tallies();
  return absl::OkStatus();
}

double Quantile(std::vector<float>& v, double q) {
  if (v.empty()) return NAN;
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * v.size()));
  std::nth_element(v.begin(), v.begin() + i, v.end());
  return v[i];
}

void PrintSummary(const ProbeOptions& options, const std::vector<ProbeRun>& results,
                  double sample_time) {
  std::vector<PendulumRun> runs;
  double steps = 0, model = 0, discarded = 0;
  for (const ProbeRun& r : results) {
    runs.push_back(r.run);
    for (const TrialRecord& x : r.run.trials) {
      steps += x.steps;
      model += x.model_updates;
      discarded += x.model_discarded;
    }
  }
  const LearningSpeed speed = SummarizeSpeed(CurveStats(runs, sample_time));
  std::cout << absl::StrFormat(
      "%s, model %s%s%s: mean reward first %.0f min %s, last 10 %% of trials %.0f, sd over runs "
      "in the last 50 %% %.0f, trials reaching the goal in the last 50 %% %.1f %%; iterations "
      "%.2fe4, ratio 1:%.2f, discarded %.0f %%\n\n",
      options.algo, options.model, options.model == "exact" ? "" : ", limit ",
      options.model == "exact" ? "" : options.limit, kEarlyMinutes,
      speed.has_early ? absl::StrFormat("%.0f", speed.early_mean) : "-", speed.late_mean,
      speed.late_sd, 100 * speed.late_goal_share, steps / runs.size() / 1e4, model / steps,
      100 * discarded / std::max(1.0, model + discarded));
  std::cout << "| answers | trials | asked per run | accepted | abs error theta', omega' | "
               "lead-in state error theta, omega | tilings differing | any tiling differs | "
               "abs reward error | target error mean, median, p90, p99 |\n"
               "|---|---|---|---|---|---|---|---|---|---|\n";
  std::string pops;
  for (int k = 0; k < kNumKinds; ++k) {
    for (int p = 0; p < kNumPhases; ++p) {
      Tally all;
      for (const ProbeRun& r : results) all.Add(r.tallies[p][k]);
      if (k == kLeadIn && all.pops > 0) {
        absl::StrAppendFormat(&pops, "| %s | %.0f | %.1f %% | %.1f %% | %.0f, %.0f, %.0f |\n",
                              kPhaseNames[p], static_cast<double>(all.pops) / results.size(),
                              100.0 * all.pops_of_real_pair / all.pops,
                              100.0 * all.pops_off_data / all.pops, Quantile(all.pop_age, 0.5),
                              Quantile(all.pop_age, 0.9), Quantile(all.pop_age, 0.99));
      }
      if (all.asked == 0) continue;
      const double n = std::max<int64_t>(1, all.accepted);
      double target_sum = 0;
      for (float e : all.target_error) target_sum += e;
      std::cout << absl::StrFormat(
          "| %s | %s | %.0f | %.1f %% | %.4f, %.3f | %s | %.1f %% | %.1f %% | %.2f | %.2f, %.2f, "
          "%.2f, %.2f |\n",
          kKindNames[k], kPhaseNames[p], static_cast<double>(all.asked) / results.size(),
          100.0 * all.accepted / all.asked, all.theta_error / n, all.omega_error / n,
          k == kLeadIn
              ? absl::StrFormat("%.4f, %.3f", all.lead_theta_error / n, all.lead_omega_error / n)
              : std::string("-"),
          100 * all.tilings_differ / n, 100.0 * all.any_tiling_differs / n, all.reward_error / n,
          target_sum / n, Quantile(all.target_error, 0.5), Quantile(all.target_error, 0.9),
          Quantile(all.target_error, 0.99));
    }
  }
  if (!pops.empty()) {
    std::cout << "\n| queue pops | trials | pops per run | the real pair of that step | in a "
                 "60 x 60 cell never visited | age in real steps: median, p90, p99 |\n"
                 "|---|---|---|---|---|---|\n"
              << pops;
  }
}

constexpr char kDescription[] =
    "Runs one configuration of `dynamem lab pendulum` (the same seeds, so the same runs) with\n"
    "every model answer checked against the exact pendulum, and prints per phase of learning:\n"
    "the state error of the accepted forward answers and lead-ins (a lead-in s-bar of s is run\n"
    "forward and compared with s), the share of the 20 tilings in which model and truth differ,\n"
    "the reward error, and the error of the TD target r + gamma max_b Q(s', b) formed from the\n"
    "answer; for ps also which pairs the queue pops. --model exact puts the simulator behind\n"
    "the agent; exact-lead-ins keeps the LLR forward model but answers exact lead-ins (where an\n"
    "exact predecessor exists), exact-lead-ins-where-llr only where the LLR accepts its own.";

}  // namespace

absl::Status RunLabPendulumProbe(const std::string& path, absl::Span<const std::string> args) {
  ProbeOptions options;
  options.jobs = std::max(1u, std::thread::hardware_concurrency());
  FlagParser parser(path,
                    "[--algo dyna|ps|ladyna] [--model llr|exact|exact-lead-ins|"
                    "exact-lead-ins-where-llr] [--limit tight|resolution|tile|none] [--runs 30] "
                    "[--trials 1000] [--seed S] [--jobs N]",
                    kDescription);
  parser.AddString("algo", &options.algo, "dyna, ps or ladyna");
  parser.AddString("model", &options.model,
                   "llr, exact, exact-lead-ins or exact-lead-ins-where-llr");
  parser.AddString("limit", &options.limit,
                   "interval limit of the LLR model (tight, resolution, tile, none)");
  parser.AddInt("runs", &options.runs, "independent runs", NumericRange::AtLeast(1));
  parser.AddInt("trials", &options.trials, "trials per run", NumericRange::AtLeast(1));
  parser.AddUint64("seed", &options.seed, "seed from which every run's seed is derived");
  parser.AddInt("planning", &options.planning, "model transitions per real step (N_m)",
                NumericRange::AtLeast(0));
  parser.AddParsed("ps-bootstrap", &options.ps.bootstrap, LeadInBootstrapName(options.ps.bootstrap),
                   ParseLeadInBootstrap,
                   "what the lead-ins of ps bootstrap on: policy or popped-pair");
  parser.AddInt("jobs", &options.jobs, "worker threads (default: all cores)",
                NumericRange::AtLeast(1));
  absl::StatusOr<bool> go = parser.ParseOrHelp(args, std::cout);
  if (!go.ok() || !*go) return go.status();
  absl::StatusOr<PendulumDynamics> dynamics = PendulumDynamics::Create();
  if (!dynamics.ok()) return dynamics.status();
  absl::StatusOr<PendulumTask> task = PendulumTask::Create();
  if (!task.ok()) return task.status();

  std::vector<ProbeRun> results(options.runs);
  std::atomic<int> next{0};
  std::mutex mutex;
  absl::Status error;  // the first run's error
  std::vector<std::thread> threads;
  for (int j = 0; j < std::min(options.jobs, options.runs); ++j) {
    threads.emplace_back([&] {
      for (int r; (r = next.fetch_add(1)) < options.runs;) {
        absl::Status s = RunOne(options, *dynamics, *task, r, &results[r]);
        if (s.ok()) continue;
        std::lock_guard<std::mutex> lock(mutex);
        if (error.ok()) error = std::move(s);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  if (!error.ok()) return error;
  PrintSummary(options, results, dynamics->sample_time());
  return absl::OkStatus();
}

}  // namespace dynamem
