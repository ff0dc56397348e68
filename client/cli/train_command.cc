#include "client/cli/train_command.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <random>
#include <system_error>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli/csv.h"
#include "client/cli/flag_parser.h"
#include "client/cli/server_flags.h"
#include "client/cli/train_simulators.h"
#include "client/lab/lab_output.h"
#include "client/lab/pendulum_grid.h"
#include "client/lib/client.h"
#include "google/protobuf/util/message_differencer.h"

namespace dynamem {
namespace {

constexpr char kDescription[] =
    "Learns a simulated system through dynamemd: the session NAME (created with the options of\n"
    "--env, --algo, --limit, --seed and --planning when it does not exist, continued when it\n"
    "does) receives every observation over the Control stream and answers every action, while\n"
    "the simulator runs here. The system and the agent are those of `dynamem lab pendulum`\n"
    "(thesis Section 4-2 and Table 4-1 defaults) and the seeds those of its run 0 for --seed, so\n"
    "a new session learns the same curve as `dynamem lab pendulum --runs 1`. --env two-link is\n"
    "the arm of Appendix C (10 tiles per dimension, --limit none). A continued session numbers\n"
    "its trials on from the trials it has seen and keeps its exploration schedule; its options\n"
    "must equal what the flags describe. A broken connection (a restarted daemon) is mended by\n"
    "resending the steps the server has not stored.\n"
    "Prints progress on stderr and a summary on stdout; with --out DIR writes\n"
    "  curve.csv  one row per trial: trial,reward,steps,model_updates,discarded,reached_goal\n"
    "             (extended when DIR holds this session's curve up to the trial before)\n"
    "  curve.png  the learning curve (Debian's /usr/bin/python3 with matplotlib)\n"
    "Any error prints one line on stderr and exits with status 2.";

const std::vector<std::string> kCurveHeader = {"trial",         "reward",    "steps",
                                               "model_updates", "discarded", "reached_goal"};
constexpr char kCurveFile[] = "curve.csv";
constexpr char kPlotScript[] = "dynamem_train_plot.py";

using Clock = std::chrono::steady_clock;

struct TrialRow {
  double reward = 0.0;
  int steps = 0;
  int64_t model_updates = 0;
  int64_t discarded = 0;
  bool reached_goal = false;
};

void Count(const v1::ControlResponse& response, TrialRow* row) {
  row->model_updates += response.model_updates();
  row->discarded += response.model_discarded();
}

// An answer that failed on a broken stream (a restarted daemon) is asked again by Reconnect,
// which resends what the server has not stored.
absl::StatusOr<int> Mend(ControlLoop& loop, absl::StatusOr<int> answer) {
  return IsStreamBreak(answer.status()) ? loop.Reconnect() : answer;
}

// core's RunTrial (core/rl/runner.cc) with the agent behind the Control stream.
absl::StatusOr<TrialRow> RunRemoteTrial(Environment& environment, ControlLoop& loop,
                                        std::mt19937_64& rng) {
  if (absl::Status s = environment.Reset(rng); !s.ok()) return s;
  TrialRow row;
  absl::StatusOr<int> action = Mend(loop, loop.Start(environment.state()));
  if (!action.ok()) return action.status();
  Count(loop.last_response(), &row);
  while (true) {
    absl::StatusOr<StepOutcome> outcome = environment.Step(*action);
    if (!outcome.ok()) return outcome.status();
    row.reward += outcome->reward;
    ++row.steps;
    if (outcome->ended()) {
      absl::Status end = loop.End(outcome->reward, environment.state(), outcome->terminal);
      if (!end.ok()) end = Mend(loop, end).status();
      if (!end.ok()) return end;
      Count(loop.last_response(), &row);
      row.reached_goal = outcome->terminal;
      return row;
    }
    action = Mend(loop, loop.Step(outcome->reward, environment.state()));
    if (!action.ok()) return action.status();
    Count(loop.last_response(), &row);
  }
}

std::string Duration(double seconds) {
  const int s = static_cast<int>(std::lround(seconds));
  return s >= 60 ? absl::StrFormat("%dm%02ds", s / 60, s % 60) : absl::StrFormat("%ds", s);
}

// Trials done, trials per second and the time left. On a terminal it redraws one line (at most
// ten times a second); into a file or pipe it writes a line per tenth of the trials.
class Progress {
 public:
  Progress(std::ostream& out, bool terminal, int total, int64_t first_trial)
      : out_(out),
        terminal_(terminal),
        total_(total),
        first_trial_(first_trial),
        start_(Clock::now()),
        last_print_(start_) {}

  void Update(int done, const TrialRow& last) {
    const Clock::time_point now = Clock::now();
    const int tenth = done * 10 / total_;
    if (done < total_ &&
        (terminal_ ? now - last_print_ < std::chrono::milliseconds(100) : tenth == last_tenth_)) {
      return;
    }
    last_print_ = now;
    last_tenth_ = tenth;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0.0;
    out_ << (terminal_ ? "\r" : "")
         << absl::StrFormat("trial %d/%d (session trial %d)  %.1f trials/s  left ~%s  reward %.1f",
                            done, total_, first_trial_ + done - 1, rate,
                            rate > 0 ? Duration((total_ - done) / rate) : std::string("?"),
                            last.reward)
         << (terminal_ ? "   " : "\n") << std::flush;
  }
  void Finish() const {
    if (terminal_) out_ << "\n" << std::flush;
  }

 private:
  std::ostream& out_;
  bool terminal_;
  int total_;
  int64_t first_trial_;
  Clock::time_point start_, last_print_;
  int last_tenth_ = -1;
};

// FAILED_PRECONDITION naming the first field where the existing session's options differ from
// what the flags describe.
absl::Status CheckSameOptions(const std::string& name, const v1::SessionOptions& expected,
                              const v1::SessionOptions& actual) {
  google::protobuf::util::MessageDifferencer differencer;
  differencer.set_message_field_comparison(google::protobuf::util::MessageDifferencer::EQUIVALENT);
  std::string report;
  differencer.ReportDifferencesToString(&report);
  if (differencer.Compare(expected, actual)) return absl::OkStatus();
  return absl::FailedPreconditionError(
      absl::StrCat("--session ", name, " exists with other options than the flags describe (",
                   report.substr(0, report.find('\n')),
                   "); give the flags it was created with, or another --session"));
}

// The rows of an existing curve of this session that end right before `first_trial`.
std::vector<std::vector<double>> EarlierRows(const std::string& path, int64_t first_trial) {
  if (first_trial == 0 || !std::filesystem::exists(path)) return {};
  absl::StatusOr<CsvTable> table = ReadCsv(path);
  if (!table.ok() || table->header != kCurveHeader || table->rows.empty() ||
      table->rows.back()[0] != first_trial - 1) {
    return {};
  }
  return table->rows;
}

double MeanReward(const std::vector<TrialRow>& rows, size_t begin, size_t end) {
  double sum = 0;
  for (size_t t = begin; t < end; ++t) sum += rows[t].reward;
  return sum / (end - begin);
}

// What `dynamem train`'s flags say.
struct TrainFlags {
  std::string env_name = "pendulum", algo, limit_name, session_name, out_dir, client_id;
  int trials = 100, planning = 3;
  uint64_t seed = 1;
  // The lab's runs keep every transition; a train session matches them while it holds them all
  // (100 pendulum trials store at most 10,000).
  uint64_t capacity = 1000000;
  bool no_plots = false;
  ServerFlags server;
};

// Parses `args` into `flags`; false: --help was answered.
absl::StatusOr<bool> ParseTrainFlags(const std::string& path, absl::Span<const std::string> args,
                                     TrainFlags* flags) {
  FlagParser parser(path,
                    "--algo sarsa|qlearning|dyna|ps|ladyna --session NAME [--env "
                    "pendulum|two-link] [--limit tight|resolution|tile|none] [--trials N] "
                    "[--seed S] [--capacity N] [--server HOST:PORT] [--out DIR]",
                    kDescription);
  parser.AddString("env", &flags->env_name, "the simulated system: pendulum or two-link");
  parser.AddString("algo", &flags->algo, "the agent: sarsa, qlearning, dyna, ps or ladyna",
                   /*required=*/true);
  parser.AddString("limit", &flags->limit_name,
                   "the model's interval limit: tight, resolution, tile, none (pendulum); empty: "
                   "tile for the pendulum, none for the two-link arm");
  parser.AddString("session", &flags->session_name, "the session to create or continue",
                   /*required=*/true);
  parser.AddInt("trials", &flags->trials, "trials to run now", NumericRange::AtLeast(1));
  parser.AddUint64("seed", &flags->seed, "seed of a new session (the lab's run 0 of this --seed)");
  parser.AddInt("planning", &flags->planning,
                "model transitions per real step of dyna, ps and ladyna (N_m)",
                NumericRange::AtLeast(0));
  parser.AddUint64("capacity", &flags->capacity,
                   "transitions a new session holds, the oldest replaced first; 0: every one (on "
                   "a daemon started with --max_capacity=0)");
  flags->server.Register(&parser);
  parser.AddString("out", &flags->out_dir, "folder for curve.csv and curve.png; empty: no files");
  parser.AddBool("no-plots", &flags->no_plots, "write curve.csv only");
  parser.AddString("client-id", &flags->client_id,
                   "names this run's Control stream; empty: one unique to the run");
  return parser.ParseOrHelp(args, std::cout);
}

// The agent the flags name, with the lab's seed of run 0.
absl::StatusOr<TrainAgent> AgentOfFlags(const TrainFlags& flags) {
  TrainAgent agent;
  absl::StatusOr<AgentKind> kind = ParseAgentKind(flags.algo);
  if (!kind.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("--algo: ", kind.status().message()));
  }
  agent.kind = *kind;
  if (!flags.limit_name.empty()) {
    absl::StatusOr<IntervalLimit> limit = ParseIntervalLimit(flags.limit_name);
    if (!limit.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("--limit: ", limit.status().message()));
    }
    agent.limit = *limit;
  }
  agent.seed = PendulumRunSeed(flags.seed, 0);
  agent.planning = flags.planning;
  return agent;
}

// The session `name`: created with `options` when it does not exist, else checked to have them.
absl::StatusOr<v1::Session> OpenSession(Client& client, const std::string& name,
                                        const v1::SessionOptions& options) {
  absl::StatusOr<v1::Session> session = client.GetSession(SessionName(name));
  if (absl::IsNotFound(session.status())) return client.CreateSession(name, options);
  if (!session.ok()) return session.status();
  if (absl::Status s = CheckSameOptions(name, options, session->options()); !s.ok()) return s;
  return session;
}

// `trials` trials of `environment` through `loop`, numbered from `first_trial` in progress and
// errors.
absl::StatusOr<std::vector<TrialRow>> RunTrials(Environment& environment, ControlLoop& loop,
                                                std::mt19937_64& rng, int trials,
                                                int64_t first_trial) {
  Progress progress(std::cerr, isatty(STDERR_FILENO) != 0, trials, first_trial);
  std::vector<TrialRow> rows;
  for (int t = 0; t < trials; ++t) {
    absl::StatusOr<TrialRow> row = RunRemoteTrial(environment, loop, rng);
    if (!row.ok()) {
      progress.Finish();
      return absl::Status(row.status().code(), absl::StrCat("session trial ", first_trial + t, ": ",
                                                            row.status().message()));
    }
    rows.push_back(*row);
    progress.Update(t + 1, *row);
  }
  progress.Finish();
  return rows;
}

// The run's line: its trials, steps, model updates, goals and mean rewards.
void PrintSummary(const TrainFlags& flags, TrainEnv env, const v1::Session& session,
                  int64_t first_trial, const std::vector<TrialRow>& rows) {
  int64_t steps = 0, model_updates = 0, discarded = 0, goals = 0;
  for (const TrialRow& row : rows) {
    steps += row.steps;
    model_updates += row.model_updates;
    discarded += row.discarded;
    goals += row.reached_goal;
  }
  const size_t tenth = std::max<size_t>(1, rows.size() / 10);
  std::cout << absl::StrFormat(
      "session %s (%s %s): trials %d-%d, %d steps, %d model updates, %d discarded, goal reached "
      "in %d trials; mean reward %.1f over the first %d trials, %.1f over the last %d\n",
      flags.session_name, TrainEnvName(env), AlgorithmName(session.options().agent().algorithm()),
      first_trial, first_trial + flags.trials - 1, steps, model_updates, discarded, goals,
      MeanReward(rows, 0, tenth), tenth, MeanReward(rows, rows.size() - tenth, rows.size()), tenth);
}

// curve.csv, the rows of this session's earlier runs first, and its plot unless --no-plots.
absl::Status WriteCurve(const TrainFlags& flags, TrainEnv env, const LabOutput& out,
                        int64_t first_trial, const std::vector<TrialRow>& rows) {
  std::vector<std::vector<double>> curve = EarlierRows(out.PathOf(kCurveFile), first_trial);
  for (size_t t = 0; t < rows.size(); ++t) {
    const TrialRow& row = rows[t];
    curve.push_back({static_cast<double>(first_trial + static_cast<int64_t>(t)), row.reward,
                     static_cast<double>(row.steps), static_cast<double>(row.model_updates),
                     static_cast<double>(row.discarded), row.reached_goal ? 1.0 : 0.0});
  }
  // 17 digits: the rewards read back equal the in-process ones bit for bit.
  if (absl::Status s = out.WriteCsv(kCurveFile, kCurveHeader, curve, 17); !s.ok()) return s;
  if (flags.no_plots) return absl::OkStatus();
  // dynamem_train_plot.py takes its style from dynamem_plot.py beside it.
  return RunPlotScript(kPlotScript, {out.dir(), absl::StrCat(TrainEnvName(env), " ", flags.algo,
                                                             ", session ", flags.session_name)});
}

}  // namespace

absl::Status RunTrain(const std::string& path, absl::Span<const std::string> args) {
  TrainFlags flags;
  absl::StatusOr<bool> run = ParseTrainFlags(path, args, &flags);
  if (!run.ok() || !*run) return run.status();
  absl::StatusOr<TrainEnv> env = ParseTrainEnv(flags.env_name);
  if (!env.ok()) return absl::InvalidArgumentError(absl::StrCat("--env: ", env.status().message()));
  absl::StatusOr<TrainAgent> agent = AgentOfFlags(flags);
  if (!agent.ok()) return agent.status();
  absl::StatusOr<std::unique_ptr<TrainSimulator>> simulator = TrainSimulator::Create(*env);
  if (!simulator.ok()) return simulator.status();
  absl::StatusOr<v1::SessionOptions> options = (*simulator)->SessionOptions(*agent);
  if (!options.ok()) return options.status();
  options->mutable_model()->set_capacity(flags.capacity);
  options->mutable_model()->set_unbounded_capacity(flags.capacity == 0);
  std::optional<LabOutput> out;
  if (!flags.out_dir.empty()) {
    absl::StatusOr<LabOutput> created = LabOutput::Create(flags.out_dir);
    if (!created.ok()) return created.status();
    out.emplace(*std::move(created));
  }

  absl::StatusOr<std::unique_ptr<Client>> client = flags.server.Connect();
  if (!client.ok()) return client.status();
  absl::StatusOr<v1::Session> session = OpenSession(**client, flags.session_name, *options);
  if (!session.ok()) return session.status();
  const v1::SessionRef ref = SessionName(flags.session_name);
  absl::StatusOr<v1::Stats> stats = (*client)->GetStats(ref);
  if (!stats.ok()) return stats.status();
  const int64_t first_trial = static_cast<int64_t>(stats->episodes());

  ControlLoopOptions loop_options;
  loop_options.client_id =
      flags.client_id.empty() ? UniqueClientId("dynamem-train") : flags.client_id;
  absl::StatusOr<std::unique_ptr<ControlLoop>> loop = (*client)->OpenControl(ref, loop_options);
  if (!loop.ok()) return loop.status();
  // The lab seeds each run's environment like its agent (the pendulum's fixed start draws
  // nothing from it).
  std::mt19937_64 rng(agent->seed);
  absl::StatusOr<std::vector<TrialRow>> rows =
      RunTrials((*simulator)->environment(), **loop, rng, flags.trials, first_trial);
  if (!rows.ok()) return rows.status();
  if (absl::Status s = (*loop)->Close(); !s.ok()) return s;
  PrintSummary(flags, *env, *session, first_trial, *rows);
  if (!out) return absl::OkStatus();
  return WriteCurve(flags, *env, *out, first_trial, *rows);
}

}  // namespace dynamem
