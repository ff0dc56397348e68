#include "client/lab/pendulum_grid.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <random>
#include <thread>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "core/rl/environment.h"
#include "core/util/angle.h"

namespace dynamem {
namespace {

using Clock = std::chrono::steady_clock;

constexpr AgentKind kAllKinds[] = {AgentKind::kSarsa, AgentKind::kQLearning, AgentKind::kDyna,
                                   AgentKind::kPs,    AgentKind::kLaDyna,    AgentKind::kDynaExact};
constexpr IntervalLimit kAllLimits[] = {IntervalLimit::kTight, IntervalLimit::kResolution,
                                        IntervalLimit::kTile, IntervalLimit::kNone};

uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Splits a comma-separated list of names, each parsed by `parse`; an empty list means `all`.
template <typename T, typename Parse, size_t N>
absl::StatusOr<std::vector<T>> ParseList(const std::string& flag, const std::string& text,
                                         Parse parse, const T (&all)[N]) {
  if (text.empty()) return std::vector<T>(all, all + N);
  std::vector<T> values;
  absl::flat_hash_set<std::string> seen;
  for (absl::string_view name : absl::StrSplit(text, ',')) {
    absl::StatusOr<T> value = parse(name);
    if (!value.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(flag, ": ", value.status().message()));
    }
    if (!seen.insert(std::string(name)).second) {
      return absl::InvalidArgumentError(absl::StrCat(flag, ": '", name, "' is listed twice"));
    }
    values.push_back(*value);
  }
  return values;
}

// The progress bar: runs done of all, and the time left extrapolated from the trials done so
// far (the work is spread evenly over time because runs are handed out run-major, every
// configuration's run r before any run r + 1). On a terminal it redraws one line; into a file
// or pipe it writes a line per tenth of the work, so logs stay short.
class Progress {
 public:
  Progress(std::ostream* out, bool terminal, int64_t total_trials, int total_runs)
      : out_(out),
        terminal_(terminal),
        total_trials_(total_trials),
        total_runs_(total_runs),
        start_(Clock::now()) {}

  void Print(int64_t trials_done, int runs_done) {
    if (out_ == nullptr) return;
    const double fraction = static_cast<double>(trials_done) / total_trials_;
    const int tenth = static_cast<int>(fraction * 10);
    if (!terminal_ && tenth == last_tenth_ && runs_done < total_runs_) return;
    last_tenth_ = tenth;
    const double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
    constexpr int kWidth = 30;
    std::string bar(static_cast<int>(fraction * kWidth), '#');
    bar.resize(kWidth, '.');
    const std::string left = trials_done > 0 ? Duration(elapsed / fraction - elapsed) : "?";
    *out_ << (terminal_ ? "\r" : "")
          << absl::StrFormat("[%s] %3.0f%%  %d/%d runs  elapsed %s  left ~%s", bar,
                             100.0 * fraction, runs_done, total_runs_, Duration(elapsed), left)
          << (terminal_ ? "   " : "\n") << std::flush;
  }
  void Finish() const {
    if (out_ != nullptr && terminal_) *out_ << "\n" << std::flush;
  }

 private:
  static std::string Duration(double seconds) {
    const int s = static_cast<int>(std::lround(seconds));
    return s >= 60 ? absl::StrFormat("%dm%02ds", s / 60, s % 60) : absl::StrFormat("%ds", s);
  }

  std::ostream* out_;
  bool terminal_;
  int64_t total_trials_;
  int total_runs_;
  Clock::time_point start_;
  int last_tenth_ = -1;
};

// Everything a worker needs, shared read-only (dynamics and task are thread-safe) except the
// counters and the first error.
struct Shared {
  const std::vector<PendulumConfig>* configs;
  const PendulumGridOptions* options;
  const PendulumDynamics* dynamics;
  const PendulumTask* task;
  std::vector<PendulumConfigResult>* results;
  std::atomic<int> next_job{0};
  std::atomic<int64_t> trials_done{0};
  std::atomic<int> runs_done{0};
  std::atomic<bool> failed{false};
  std::mutex mutex;  // guards error and wakes the progress printer
  std::condition_variable changed;
  absl::Status error;
};

// The greedy action's voltage over the policy raster.
std::vector<double> GreedyPolicy(const TdAgent& agent, const Task& task, const StateGrid& grid) {
  const QFunction& q = agent.q_function();
  std::vector<double> policy(grid.size());
  std::vector<double> values(q.num_actions());
  Features features;
  for (int cell = 0; cell < grid.size(); ++cell) {
    const double state[2] = {grid.Theta(cell), grid.Omega(cell)};
    q.Encode(state, &features);
    q.Values(features, absl::MakeSpan(values));
    const int best =
        static_cast<int>(std::max_element(values.begin(), values.end()) - values.begin());
    policy[cell] = task.action(best)[0];
  }
  return policy;
}

absl::Status RunOne(Shared& shared, const PendulumConfig& config, int run, PendulumRun* out,
                    std::vector<double>* policy) {
  const PendulumGridOptions& options = *shared.options;
  const uint64_t seed = PendulumRunSeed(options.seed, run);
  AgentConfig agent_config;
  agent_config.kind = config.kind;
  agent_config.limit = config.limit;
  agent_config.q.seed = seed;
  agent_config.q.init_low = options.q_init_low;
  agent_config.q.init_high = options.q_init_high;
  agent_config.td.seed = seed + 2;  // the value function uses seed and seed + 1
  agent_config.td.alpha = options.alpha;
  agent_config.td.planning.max_transitions = options.planning;
  agent_config.ps = options.ps;
  // The agents that never ask for lead-ins skip the inverse memory.
  agent_config.model.lead_ins = UsesLeadIns(config.kind);
  out->density.assign(options.density_grid.size(), 0);
  const StateGrid& density_grid = options.density_grid;
  std::vector<int64_t>& density = out->density;
  agent_config.on_model_update = [&density, &density_grid](absl::Span<const double> state, int) {
    ++density[density_grid.CellOf(state[0], state[1])];
  };
  absl::StatusOr<std::unique_ptr<TdAgent>> agent =
      MakeAgent(agent_config, *shared.task, shared.dynamics);
  if (!agent.ok()) return agent.status();
  absl::StatusOr<SimulatedEnvironment> environment =
      SimulatedEnvironment::Create(*shared.dynamics, *shared.task);
  if (!environment.ok()) return environment.status();
  // RunTrials' loop, one trial at a time for the progress bar (the task's start is fixed, so
  // the start-state generator draws nothing).
  std::mt19937_64 rng(seed);
  out->trials.reserve(options.trials);
  for (int t = 0; t < options.trials && !shared.failed.load(); ++t) {
    absl::StatusOr<TrialRecord> record = RunTrial(*environment, **agent, rng);
    if (!record.ok()) {
      return absl::Status(record.status().code(),
                          absl::StrCat(config.label(), ", run ", run, ", trial ", t, ": ",
                                       record.status().message()));
    }
    out->trials.push_back(*record);
    shared.trials_done.fetch_add(1);
  }
  if (run == 0) *policy = GreedyPolicy(**agent, *shared.task, options.policy_grid);
  return absl::OkStatus();
}

void Worker(Shared& shared) {
  const int num_configs = static_cast<int>(shared.configs->size());
  const int total = num_configs * shared.options->runs;
  while (!shared.failed.load()) {
    const int job = shared.next_job.fetch_add(1);
    if (job >= total) return;
    const int run = job / num_configs, c = job % num_configs;
    PendulumConfigResult& result = (*shared.results)[c];
    absl::Status status = RunOne(shared, result.config, run, &result.runs[run], &result.policy);
    std::lock_guard<std::mutex> lock(shared.mutex);
    if (!status.ok() && !shared.failed.exchange(true)) shared.error = std::move(status);
    shared.runs_done.fetch_add(1);
    shared.changed.notify_all();
  }
}

}  // namespace

std::string PendulumConfig::algo_name() const { return std::string(AgentKindName(kind)); }

std::string PendulumConfig::limit_name() const {
  return has_limit ? std::string(IntervalLimitName(limit)) : std::string();
}

std::string PendulumConfig::label() const {
  return has_limit ? absl::StrCat(algo_name(), " ", limit_name()) : algo_name();
}

absl::StatusOr<std::vector<PendulumConfig>> ParsePendulumGrid(const std::string& algos,
                                                              const std::string& limits) {
  absl::StatusOr<std::vector<AgentKind>> kinds =
      ParseList<AgentKind>("--algos", algos, ParseAgentKind, kAllKinds);
  if (!kinds.ok()) return kinds.status();
  absl::StatusOr<std::vector<IntervalLimit>> limit_list =
      ParseList<IntervalLimit>("--limits", limits, ParseIntervalLimit, kAllLimits);
  if (!limit_list.ok()) return limit_list.status();
  std::vector<PendulumConfig> configs;
  for (AgentKind kind : *kinds) {
    if (!UsesLearnedModel(kind)) {
      configs.push_back({kind, IntervalLimit::kTile, false});
      continue;
    }
    for (IntervalLimit limit : *limit_list) configs.push_back({kind, limit, true});
  }
  return configs;
}

uint64_t PendulumRunSeed(uint64_t seed, int run) {
  return SplitMix64(SplitMix64(seed) + static_cast<uint64_t>(run));
}

int StateGrid::CellOf(double theta, double omega) const {
  const double u = (WrapAngle(theta) + M_PI) / (2 * M_PI);
  const double v =
      (std::clamp(omega, -max_velocity, max_velocity) + max_velocity) / (2 * max_velocity);
  const int i = std::min(static_cast<int>(u * theta_cells), theta_cells - 1);
  const int j = std::min(static_cast<int>(v * omega_cells), omega_cells - 1);
  return j * theta_cells + i;
}

double StateGrid::Theta(int cell) const {
  return -M_PI + (cell % theta_cells + 0.5) * 2 * M_PI / theta_cells;
}

double StateGrid::Omega(int cell) const {
  return -max_velocity + (cell / theta_cells + 0.5) * 2 * max_velocity / omega_cells;
}

std::vector<TrialStats> CurveStats(const std::vector<PendulumRun>& runs, double sample_time) {
  const int n = static_cast<int>(runs.size());
  const size_t trials = runs[0].trials.size();
  std::vector<TrialStats> stats(trials);
  std::vector<int64_t> cumulative(n, 0);
  for (size_t t = 0; t < trials; ++t) {
    double sum = 0, sum_sq = 0, steps = 0, goals = 0;
    TrialStats& x = stats[t];
    x.low = INFINITY;
    x.high = -INFINITY;
    for (int r = 0; r < n; ++r) {
      const TrialRecord& record = runs[r].trials[t];
      cumulative[r] += record.steps;
      steps += cumulative[r];
      sum += record.reward;
      sum_sq += record.reward * record.reward;
      x.low = std::min(x.low, record.reward);
      x.high = std::max(x.high, record.reward);
      goals += record.reached_goal;
    }
    x.mean = sum / n;
    x.sd = n > 1 ? std::sqrt(std::max(0.0, (sum_sq - n * x.mean * x.mean) / (n - 1))) : 0.0;
    x.minutes = sample_time / 60.0 * steps / n;
    x.goal_share = goals / n;
  }
  return stats;
}

LearningSpeed SummarizeSpeed(const std::vector<TrialStats>& stats) {
  const size_t trials = stats.size();
  const size_t late_start = trials - std::max<size_t>(1, trials / 10);
  const size_t half = trials / 2;
  double early_sum = 0, late_sum = 0, sd_sum = 0, goal_sum = 0;
  int early_n = 0;
  for (size_t t = 0; t < trials; ++t) {
    if (stats[t].minutes <= kEarlyMinutes) {
      early_sum += stats[t].mean;
      ++early_n;
    }
    if (t >= late_start) late_sum += stats[t].mean;
    if (t >= half) {
      sd_sum += stats[t].sd;
      goal_sum += stats[t].goal_share;
    }
  }
  LearningSpeed speed;
  speed.has_early = early_n > 0;
  speed.early_mean = early_n > 0 ? early_sum / early_n : 0.0;
  speed.late_mean = late_sum / (trials - late_start);
  speed.late_sd = sd_sum / (trials - half);
  speed.late_goal_share = goal_sum / (trials - half);
  return speed;
}

absl::StatusOr<std::vector<PendulumConfigResult>> RunPendulumGrid(
    const std::vector<PendulumConfig>& configs, const PendulumGridOptions& options) {
  if (options.runs < 1 || options.trials < 1 || options.jobs < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("PendulumGridOptions: runs, trials and jobs must be >= 1, got ", options.runs,
                     ", ", options.trials, ", ", options.jobs));
  }
  absl::StatusOr<PendulumDynamics> dynamics = PendulumDynamics::Create();
  if (!dynamics.ok()) return dynamics.status();
  absl::StatusOr<PendulumTask> task = PendulumTask::Create();
  if (!task.ok()) return task.status();
  std::vector<PendulumConfigResult> results(configs.size());
  for (size_t c = 0; c < configs.size(); ++c) {
    results[c].config = configs[c];
    results[c].runs.resize(options.runs);
  }
  Shared shared;
  shared.configs = &configs;
  shared.options = &options;
  shared.dynamics = &*dynamics;
  shared.task = &*task;
  shared.results = &results;
  const int total_runs = static_cast<int>(configs.size()) * options.runs;
  Progress progress(options.progress, options.progress_is_terminal,
                    static_cast<int64_t>(total_runs) * options.trials, total_runs);
  std::vector<std::thread> workers;
  const int jobs = std::min(options.jobs, total_runs);
  for (int j = 0; j < jobs; ++j) workers.emplace_back(Worker, std::ref(shared));
  {
    std::unique_lock<std::mutex> lock(shared.mutex);
    while (shared.runs_done.load() < total_runs && !shared.failed.load()) {
      progress.Print(shared.trials_done.load(), shared.runs_done.load());
      shared.changed.wait_for(lock, std::chrono::milliseconds(500));
    }
    if (!shared.failed.load()) progress.Print(shared.trials_done.load(), total_runs);
  }
  for (std::thread& worker : workers) worker.join();
  progress.Finish();
  if (shared.failed.load()) return shared.error;
  return results;
}

}  // namespace dynamem
