// `dynamem lab pendulum`: thesis Chapter 4's learning experiments on the DCSC pendulum. The runs
// come from RunPendulumGrid; this file parses the flags and writes the curves, the tables, the
// rasters and the plots.
#include "client/lab/pendulum.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli/csv.h"
#include "client/cli/flag_parser.h"
#include "client/lab/lab_output.h"
#include "client/lab/pendulum_grid.h"

namespace dynamem {
namespace {

constexpr char kDescription[] =
    "Learns the swing-up of the simulated DCSC pendulum (thesis Section 4-2: Ts = 0.03 s, actions\n"
    "{-3, 0, 3} V, start hanging at rest, LQR reward, goal |theta| < 10 deg and |omega| < 0.3\n"
    "rad/s, 100 steps per trial) with each configuration of --algos x --limits (the limits apply\n"
    "to dyna, ps and ladyna only: tight [0.001, 0.01], resolution [0.01, 0.1], tile [0.2094,\n"
    "2.0944], none [inf, inf]), --runs independent runs of --trials trials each with the thesis'\n"
    "parameters. Run r uses a seed derived from --seed and r only. Writes:\n"
    "  curves.csv      one row per run and trial: algo,limit,run,trial,reward,steps,\n"
    "                  real_updates,model_updates,discarded,reached_goal\n"
    "  curve_stats.csv per configuration and trial: learning time (mean over runs of the\n"
    "                  cumulative steps * Ts, minutes) and mean, sd, min, max of the reward\n"
    "  table-4-2.md    iterations, value-function updates, model-to-real ratio, share discarded\n"
    "  table-4-3.md    mean and maximum computation time per step, microseconds\n"
    "  first-goal.md   the trial and learning time when the goal is first reached\n"
    "  learning-speed.md  mean reward over the first 5 minutes and the last 10 % of trials, the\n"
    "                  spread over runs and the share of trials reaching the goal late in\n"
    "                  learning\n"
    "  policy.csv      the greedy voltage of run 0's final value function over (theta, omega)\n"
    "  density.csv     model updates per (theta, omega) cell, mean per run (Figs. 4-6, 4-13)\n"
    "  *.png           learning curves (Figs. 4-4, 4-5, 4-7 to 4-12), policies, densities";

const std::vector<std::string> kCurvesHeader = {
    "algo",  "limit",        "run",           "trial",     "reward",
    "steps", "real_updates", "model_updates", "discarded", "reached_goal"};

double Minutes(int64_t steps, double sample_time) { return steps * sample_time / 60.0; }

// "[0.2094, 2.0944]" for a limit, "-" without one.
std::string LimitText(const PendulumConfig& config) {
  if (!config.has_limit) return "-";
  absl::StatusOr<std::vector<double>> values = IntervalLimitValues(config.limit, 2);
  if (!values.ok()) return config.limit_name();
  const auto cell = [](double v) { return std::isinf(v) ? std::string("inf") : absl::StrCat(v); };
  return absl::StrCat(config.limit_name(), " [", cell((*values)[0]), ", ", cell((*values)[1]), "]");
}

absl::Status WriteCurves(const LabOutput& out, const std::vector<PendulumConfigResult>& results) {
  absl::StatusOr<CsvWriter> writer = CsvWriter::Open(out.PathOf("curves.csv"), kCurvesHeader);
  if (!writer.ok()) return writer.status();
  for (const PendulumConfigResult& result : results) {
    const std::string algo = result.config.algo_name(), limit = result.config.limit_name();
    for (size_t r = 0; r < result.runs.size(); ++r) {
      const std::vector<TrialRecord>& trials = result.runs[r].trials;
      for (size_t t = 0; t < trials.size(); ++t) {
        const TrialRecord& x = trials[t];
        writer->TextRow({algo, limit, absl::StrCat(r), absl::StrCat(t),
                         CsvWriter::FormatCell(x.reward), absl::StrCat(x.steps),
                         absl::StrCat(x.real_updates), absl::StrCat(x.model_updates),
                         absl::StrCat(x.model_discarded), x.reached_goal ? "1" : "0"});
      }
    }
  }
  if (absl::Status s = writer->Close(); !s.ok()) return s;
  std::cout << "wrote " << writer->path() << "\n";
  return absl::OkStatus();
}

absl::Status WriteMarkdown(const LabOutput& out, const std::string& name, const std::string& text) {
  const std::string path = out.PathOf(name);
  std::ofstream file(path);
  file << text;
  file.close();
  if (!file) return absl::PermissionDeniedError(absl::StrCat("cannot write ", path));
  std::cout << "wrote " << path << "\n";
  return absl::OkStatus();
}

// Writes curve_stats.csv (CurveStats per configuration and trial) and learning-speed.md (each
// curve in the three numbers of SummarizeSpeed).
absl::Status WriteCurveStats(const LabOutput& out, const std::vector<PendulumConfigResult>& results,
                             double sample_time) {
  absl::StatusOr<CsvWriter> writer = CsvWriter::Open(
      out.PathOf("curve_stats.csv"),
      {"algo", "limit", "trial", "minutes", "mean", "sd", "min", "max", "goal_share"});
  if (!writer.ok()) return writer.status();
  std::string speed = absl::StrFormat(
      "| Algorithm | Limit | Mean reward, first %.0f min | Mean reward, last 10 %% of trials | "
      "sd over runs, last 50 %% of trials | Trials reaching the goal, last 50 %% |\n"
      "|---|---|---|---|---|---|\n",
      kEarlyMinutes);
  for (const PendulumConfigResult& result : results) {
    const std::vector<TrialStats> stats = CurveStats(result.runs, sample_time);
    for (size_t t = 0; t < stats.size(); ++t) {
      const TrialStats& x = stats[t];
      writer->TextRow({result.config.algo_name(), result.config.limit_name(), absl::StrCat(t),
                       CsvWriter::FormatCell(x.minutes), CsvWriter::FormatCell(x.mean),
                       CsvWriter::FormatCell(x.sd), CsvWriter::FormatCell(x.low),
                       CsvWriter::FormatCell(x.high), CsvWriter::FormatCell(x.goal_share)});
    }
    const LearningSpeed s = SummarizeSpeed(stats);
    absl::StrAppendFormat(&speed, "| %s | %s | %s | %.0f | %.0f | %.1f %% |\n",
                          result.config.algo_name(), LimitText(result.config),
                          s.has_early ? absl::StrFormat("%.0f", s.early_mean) : "-", s.late_mean,
                          s.late_sd, 100 * s.late_goal_share);
  }
  if (absl::Status s = writer->Close(); !s.ok()) return s;
  std::cout << "wrote " << writer->path() << "\n";
  std::cout << "\n" << speed << "\n";
  return WriteMarkdown(out, "learning-speed.md", speed);
}

absl::Status WriteRasters(const LabOutput& out, const std::vector<PendulumConfigResult>& results,
                          const PendulumGridOptions& options) {
  absl::StatusOr<CsvWriter> policy =
      CsvWriter::Open(out.PathOf("policy.csv"), {"algo", "limit", "theta", "omega", "voltage"});
  if (!policy.ok()) return policy.status();
  absl::StatusOr<CsvWriter> density = CsvWriter::Open(
      out.PathOf("density.csv"), {"algo", "limit", "theta", "omega", "model_updates"});
  if (!density.ok()) return density.status();
  for (const PendulumConfigResult& result : results) {
    const std::string algo = result.config.algo_name(), limit = result.config.limit_name();
    const StateGrid& p = options.policy_grid;
    for (int cell = 0; cell < p.size(); ++cell) {
      policy->TextRow({algo, limit, CsvWriter::FormatCell(p.Theta(cell), 6),
                       CsvWriter::FormatCell(p.Omega(cell), 6),
                       CsvWriter::FormatCell(result.policy[cell])});
    }
    const StateGrid& d = options.density_grid;
    std::vector<double> mean(d.size(), 0.0);
    for (const PendulumRun& run : result.runs) {
      for (int cell = 0; cell < d.size(); ++cell) mean[cell] += run.density[cell];
    }
    if (std::all_of(mean.begin(), mean.end(), [](double m) { return m == 0.0; })) continue;
    for (int cell = 0; cell < d.size(); ++cell) {
      density->TextRow({algo, limit, CsvWriter::FormatCell(d.Theta(cell), 6),
                        CsvWriter::FormatCell(d.Omega(cell), 6),
                        CsvWriter::FormatCell(mean[cell] / result.runs.size(), 6)});
    }
  }
  for (CsvWriter* writer : {&*policy, &*density}) {
    if (absl::Status s = writer->Close(); !s.ok()) return s;
    std::cout << "wrote " << writer->path() << "\n";
  }
  return absl::OkStatus();
}

// Table 4-2 (averages over runs), Table 4-3 and the first goal, as Markdown.
absl::Status WriteTables(const LabOutput& out, const std::vector<PendulumConfigResult>& results,
                         double sample_time) {
  std::string t42 =
      "| Algorithm | Limit [d_theta, d_omega] | Iterations [1e4] | Updates [1e4] | Ratio "
      "real:model | Model answers discarded |\n|---|---|---|---|---|---|\n";
  std::string t43 =
      "| Algorithm | Limit | Mean per step [us] | Max per step [us] |\n|---|---|---|---|\n";
  std::string goal =
      "| Algorithm | Limit | Runs reaching the goal | First goal: trial (mean) | First goal: "
      "learning time [min] (mean) |\n|---|---|---|---|---|\n";
  for (const PendulumConfigResult& result : results) {
    const double runs = result.runs.size();
    double steps = 0, real = 0, model = 0, discarded = 0, time_us = 0, max_us = 0;
    double goal_runs = 0, goal_trial = 0, goal_minutes = 0;
    for (const PendulumRun& run : result.runs) {
      for (const TrialRecord& x : run.trials) {
        steps += x.steps;
        real += x.real_updates;
        model += x.model_updates;
        discarded += x.model_discarded;
        time_us += x.mean_step_us * x.steps;
        max_us = std::max(max_us, x.max_step_us);
      }
      const FirstGoal first = FindFirstGoal(run.trials);
      if (first.trial >= 0) {
        ++goal_runs;
        goal_trial += first.trial + 1;
        goal_minutes += Minutes(first.steps, sample_time);
      }
    }
    const std::string algo = result.config.algo_name(), limit = LimitText(result.config);
    const double answers = model + discarded;
    absl::StrAppendFormat(
        &t42, "| %s | %s | %.2f | %.2f | 1:%.2f | %s |\n", algo, limit, steps / runs / 1e4,
        (real + model) / runs / 1e4, model / real,
        answers > 0 ? absl::StrFormat("%.0f %%", 100 * discarded / answers) : std::string("-"));
    absl::StrAppendFormat(&t43, "| %s | %s | %.2f | %.1f |\n", algo, limit, time_us / steps,
                          max_us);
    absl::StrAppendFormat(&goal, "| %s | %s | %.0f / %.0f | %s | %s |\n", algo, limit, goal_runs,
                          runs,
                          goal_runs > 0 ? absl::StrFormat("%.1f", goal_trial / goal_runs) : "-",
                          goal_runs > 0 ? absl::StrFormat("%.2f", goal_minutes / goal_runs) : "-");
  }
  std::cout << "\n" << t42 << "\n" << t43 << "\n" << goal << "\n";
  for (const auto& [name, text] : {std::pair<const char*, const std::string&>{"table-4-2.md", t42},
                                   {"table-4-3.md", t43},
                                   {"first-goal.md", goal}}) {
    if (absl::Status s = WriteMarkdown(out, name, text); !s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RunLabPendulum(const std::string& path, absl::Span<const std::string> args) {
  std::string algos, limits;
  PendulumGridOptions options;
  options.jobs = std::max(1u, std::thread::hardware_concurrency());
  std::string out_dir = "lab-out/pendulum";
  bool no_plots = false;
  FlagParser parser(path,
                    "[--algos sarsa,qlearning,dyna,ps,ladyna,dyna-exact] [--limits "
                    "tight,resolution,tile,none] [--runs 30] [--trials 1000] [--seed S] "
                    "[--alpha 0.8] [--q-init-low 0] [--q-init-high 1] [--ps-bootstrap "
                    "policy|popped-pair] [--jobs N] "
                    "[--out DIR]",
                    kDescription);
  parser.AddString("algos", &algos,
                   "comma-separated algorithms (sarsa, qlearning, dyna, ps, ladyna, dyna-exact); "
                   "empty: all");
  parser.AddString("limits", &limits,
                   "comma-separated interval limits (tight, resolution, tile, none); empty: all");
  parser.AddInt("runs", &options.runs, "independent runs per configuration",
                NumericRange::AtLeast(1));
  parser.AddInt("trials", &options.trials, "trials per run", NumericRange::AtLeast(1));
  parser.AddUint64("seed", &options.seed, "seed from which every run's seed is derived");
  parser.AddInt("planning", &options.planning,
                "model transitions per real step of dyna, ps, ladyna, dyna-exact (N_m)",
                NumericRange::AtLeast(0));
  parser.AddDouble("alpha", &options.alpha, "learning rate of the real and the model updates",
                   NumericRange{0.0, 1.0, true, false});
  parser.AddDouble("q-init-low", &options.q_init_low,
                   "every tile weight starts uniformly in [q-init-low, q-init-high]");
  parser.AddDouble("q-init-high", &options.q_init_high, "see --q-init-low");
  parser.AddParsed("ps-bootstrap", &options.ps.bootstrap, LeadInBootstrapName(options.ps.bootstrap),
                   ParseLeadInBootstrap,
                   "what the lead-ins of ps bootstrap on: policy (the policy's action at the "
                   "popped state) or popped-pair (Algorithm 4 line 12 as printed)");
  parser.AddInt("jobs", &options.jobs, "worker threads (default: all cores)",
                NumericRange::AtLeast(1));
  parser.AddString("out", &out_dir, "folder for the CSV, Markdown and PNG files");
  parser.AddBool("no-plots", &no_plots, "write the CSV and Markdown files only");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  if (!std::isfinite(options.q_init_low) || !std::isfinite(options.q_init_high) ||
      options.q_init_low > options.q_init_high) {
    return absl::InvalidArgumentError(
        absl::StrCat("--q-init-low, --q-init-high: must be finite with low <= high, got ",
                     options.q_init_low, " and ", options.q_init_high));
  }
  absl::StatusOr<std::vector<PendulumConfig>> configs = ParsePendulumGrid(algos, limits);
  if (!configs.ok()) return configs.status();
  absl::StatusOr<LabOutput> out = LabOutput::Create(out_dir);
  if (!out.ok()) return out.status();

  options.progress = &std::cerr;
  options.progress_is_terminal = isatty(STDERR_FILENO) != 0;
  absl::StatusOr<std::vector<PendulumConfigResult>> results = RunPendulumGrid(*configs, options);
  if (!results.ok()) return results.status();
  const double sample_time = PendulumOptions().sample_time;
  if (absl::Status s = WriteCurves(*out, *results); !s.ok()) return s;
  if (absl::Status s = WriteCurveStats(*out, *results, sample_time); !s.ok()) return s;
  if (absl::Status s = WriteRasters(*out, *results, options); !s.ok()) return s;
  if (absl::Status s = WriteTables(*out, *results, sample_time); !s.ok()) return s;
  return no_plots ? absl::OkStatus() : out->Plot("pendulum");
}

}  // namespace dynamem
