// End-to-end runs of the remote `dynamem` commands against the real dynamemd: stats, sessions,
// predict and leadin, snapshots and export/import round trips (identical predictions), the
// transition CSV import, and the errors (one line, exit status 2, the daemon unharmed).
#include <cmath>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/client.h"
#include "core/rl/environment.h"
#include "core/sim/pendulum.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/remote_testing.h"

namespace dynamem {
namespace {

using ::dynamem::testing::ExpectCliError;
using ::dynamem::testing::FreeLoopbackPort;
using ::dynamem::testing::JsonNumber;
using ::dynamem::testing::ReadTable;
using ::dynamem::testing::RunResult;
using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;

class ClientCliTest : public ::dynamem::testing::RemoteTest {
 protected:
  std::string WriteFile(const std::string& name, const std::string& text) const {
    const std::string path = Dir() + "/" + name;
    std::ofstream(path) << text;
    return path;
  }
  // Queries spread over the pendulum's state space, one per action.
  std::string Queries() const {
    std::string text = "theta,omega,action\n";
    for (int i = 0; i < 8; ++i) {
      absl::StrAppend(&text, -3.0 + 0.8 * i, ",", -5.0 + 1.5 * i, ",", i % 3, "\n");
    }
    return WriteFile("queries.csv", text);
  }
  std::string Predict(const std::string& session, const std::string& queries) const {
    const RunResult run =
        Remote(absl::StrCat("predict --session ", session, " --queries ", queries, " --json"));
    EXPECT_EQ(run.exit_code, 0) << run.err;
    return run.out;
  }
};

TEST_F(ClientCliTest, StatsJsonHasTheCounters) {
  const std::string out = Dir() + "/ps";
  ASSERT_NO_FATAL_FAILURE(Train("counted", "ps", 5, out));
  const RunResult run = Remote("stats --session counted --json");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  double steps = 0, model_updates = 0, discarded = 0;
  for (const std::vector<double>& row : ReadTable(out + "/curve.csv").rows) {
    steps += row[2];
    model_updates += row[3];
    discarded += row[4];
  }
  EXPECT_EQ(JsonNumber(run.out, "steps"), steps);
  EXPECT_EQ(JsonNumber(run.out, "model_updates"), model_updates);
  EXPECT_EQ(JsonNumber(run.out, "discarded"), discarded);
  ASSERT_TRUE(JsonNumber(run.out, "memory_samples").has_value()) << run.out;
  EXPECT_GT(*JsonNumber(run.out, "memory_samples"), 0);
  EXPECT_LE(*JsonNumber(run.out, "memory_samples"), steps);
  EXPECT_EQ(JsonNumber(run.out, "episodes"), 5);
  const RunResult text = Remote("stats --session counted");
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_THAT(text.out, HasSubstr(absl::StrCat("steps ", steps, "\n")));
}

// The divergence and memory fields, in JSON and as text, are GetStats' own.
TEST_F(ClientCliTest, StatsPrintsTheDivergenceAndMemoryFieldsOfGetStats) {
  ASSERT_NO_FATAL_FAILURE(Train("watched", "dyna", 3, Dir() + "/dyna"));
  ClientOptions options;
  options.address = daemon_->address();
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  ASSERT_TRUE(client.ok()) << client.status();
  const absl::StatusOr<v1::Stats> stats = (*client)->GetStats(SessionName("watched"));
  ASSERT_TRUE(stats.ok()) << stats.status();
  ASSERT_GT(stats->estimated_bytes(), 0u);
  ASSERT_LT(stats->q_min(), stats->q_max());  // three trials moved the values
  const RunResult run = Remote("stats --session watched --json");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(JsonNumber(run.out, "refused_updates"), stats->refused_updates());
  EXPECT_EQ(JsonNumber(run.out, "q_min"), stats->q_min());
  EXPECT_EQ(JsonNumber(run.out, "q_max"), stats->q_max());
  EXPECT_EQ(JsonNumber(run.out, "estimated_bytes"), stats->estimated_bytes());
  EXPECT_EQ(JsonNumber(run.out, "daemon_estimated_bytes"), stats->daemon_estimated_bytes());
  EXPECT_EQ(JsonNumber(run.out, "memory_budget_bytes"), stats->memory_budget_bytes());
  EXPECT_THAT(run.out, HasSubstr(stats->diverged() ? "\"diverged\":true" : "\"diverged\":false"));
  const RunResult text = Remote("stats --session watched");
  ASSERT_EQ(text.exit_code, 0) << text.err;
  for (const auto& [name, value] : std::vector<std::pair<std::string, uint64_t>>{
           {"refused_updates", stats->refused_updates()},
           {"estimated_bytes", stats->estimated_bytes()},
           {"daemon_estimated_bytes", stats->daemon_estimated_bytes()},
           {"memory_budget_bytes", stats->memory_budget_bytes()},
           {"diverged", stats->diverged() ? 1 : 0}}) {
    EXPECT_THAT(text.out, HasSubstr(absl::StrCat("\n", name, " ", value, "\n"))) << text.out;
  }
  EXPECT_THAT(text.out, HasSubstr("\nq_min "));
  EXPECT_THAT(text.out, HasSubstr("\nq_max "));
}

// Doubles print in their shortest round-trip form: the first trial's epsilon is 0.1, not
// 0.10000000000000001.
TEST_F(ClientCliTest, StatsJsonPrintsShortestRoundTripDoubles) {
  ASSERT_NO_FATAL_FAILURE(Train("fresh", "sarsa", 1, Dir() + "/fresh"));
  const RunResult run = Remote("stats --session fresh --json");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("\"epsilon\":0.1,")) << run.out;
}

TEST_F(ClientCliTest, SessionsListsTheSessions) {
  ASSERT_NO_FATAL_FAILURE(Train("first", "sarsa", 1, Dir() + "/first"));
  ASSERT_NO_FATAL_FAILURE(Train("second", "dyna", 1, Dir() + "/second"));
  const RunResult run = Remote("sessions");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, StartsWith("name "));
  EXPECT_THAT(run.out, HasSubstr("first "));
  EXPECT_THAT(run.out, HasSubstr("second "));
  EXPECT_THAT(run.out, HasSubstr("theta,omega"));
  const RunResult json = Remote("sessions --json");
  ASSERT_EQ(json.exit_code, 0) << json.err;
  EXPECT_THAT(json.out, HasSubstr("\"name\":\"first\""));
  EXPECT_THAT(json.out, HasSubstr("\"algorithm\":\"dyna\""));
  // The k each session runs with, as stored: the thesis' 5 for `dynamem train --env pendulum`.
  EXPECT_THAT(json.out, HasSubstr("\"k\":5,"));
}

TEST_F(ClientCliTest, PredictAndLeadInAnswerFromTheSessionsModel) {
  ASSERT_NO_FATAL_FAILURE(Train("model", "ps", 5, Dir() + "/model"));
  const RunResult csv = Remote(absl::StrCat("predict --session model --queries ", Queries()));
  ASSERT_EQ(csv.exit_code, 0) << csv.err;
  const absl::StatusOr<CsvTable> table = ParseCsv(csv.out, "stdout");
  ASSERT_TRUE(table.ok()) << table.status() << csv.out;
  EXPECT_EQ(table->header,
            (std::vector<std::string>{"pred_theta", "pi_theta", "pred_omega", "pi_omega",
                                      "pred_reward", "pi_reward", "k", "accepted"}));
  const RunResult one = Remote("predict --session model --state 3.1,0.5 --action 2 --json");
  ASSERT_EQ(one.exit_code, 0) << one.err;
  EXPECT_THAT(one.out, StartsWith("{\"predictions\":[{\"verdict\":"));
  const RunResult lead_in = Remote("leadin --session model --target 3.0,0.2");
  ASSERT_EQ(lead_in.exit_code, 0) << lead_in.err;
  EXPECT_THAT(lead_in.out, StartsWith("action,theta,pi_theta,omega,pi_omega,k,accepted\n"));
  EXPECT_EQ(std::count(lead_in.out.begin(), lead_in.out.end(), '\n'), 4);  // 3 actions
}

TEST_F(ClientCliTest, SnapshotRoundTripGivesIdenticalPredictions) {
  ASSERT_NO_FATAL_FAILURE(Train("live", "ps", 5, Dir() + "/live"));
  const std::string queries = Queries();
  const std::string before = Predict("live", queries);
  const RunResult created = Remote("snapshot create --session live --name early");
  ASSERT_EQ(created.exit_code, 0) << created.err;
  EXPECT_THAT(created.out, HasSubstr("snapshot early of session live"));
  const RunResult list = Remote("snapshot list --json");
  ASSERT_EQ(list.exit_code, 0) << list.err;
  EXPECT_THAT(list.out, HasSubstr("\"name\":\"early\""));
  EXPECT_THAT(list.out, HasSubstr("\"session\":\"live\""));

  ASSERT_NO_FATAL_FAILURE(Train("live", "ps", 5, Dir() + "/live"));  // the session moves on
  EXPECT_NE(Predict("live", queries), before);
  const RunResult restored = Remote("snapshot restore --name early --new-session copy");
  ASSERT_EQ(restored.exit_code, 0) << restored.err;
  EXPECT_EQ(Predict("copy", queries), before);
  const RunResult replaced = Remote("snapshot restore --name early --replace live");
  ASSERT_EQ(replaced.exit_code, 0) << replaced.err;
  EXPECT_EQ(Predict("live", queries), before);

  const RunResult deleted = Remote("snapshot delete --name early");
  ASSERT_EQ(deleted.exit_code, 0) << deleted.err;
  EXPECT_THAT(Remote("snapshot list").out, Not(HasSubstr("early")));
  const RunResult gone = Remote("snapshot restore --name early --new-session again");
  EXPECT_EQ(gone.exit_code, 2);
  EXPECT_THAT(gone.err, StartsWith("dynamem snapshot restore: "));
  EXPECT_EQ(std::count(gone.err.begin(), gone.err.end(), '\n'), 1) << gone.err;
}

TEST_F(ClientCliTest, ExportImportRoundTripGivesIdenticalPredictions) {
  ASSERT_NO_FATAL_FAILURE(Train("original", "ps", 5, Dir() + "/original"));
  const std::string file = Dir() + "/original.dynamem";
  const RunResult exported = Remote(absl::StrCat("export --session original --out ", file));
  ASSERT_EQ(exported.exit_code, 0) << exported.err;
  EXPECT_THAT(exported.out, HasSubstr(absl::StrCat("wrote ", file)));
  const RunResult imported = Remote(absl::StrCat("import --file ", file, " --session imported"));
  ASSERT_EQ(imported.exit_code, 0) << imported.err;
  const std::string queries = Queries();
  EXPECT_EQ(Predict("imported", queries), Predict("original", queries));
  const RunResult a = Remote("stats --session original --json");
  const RunResult b = Remote("stats --session imported --json");
  EXPECT_EQ(JsonNumber(a.out, "memory_samples"), JsonNumber(b.out, "memory_samples"));
  // The same lead-ins: the inverse model came along too.
  EXPECT_EQ(Remote("leadin --session imported --target 0.1,0.2").out,
            Remote("leadin --session original --target 0.1,0.2").out);

  // A truncated copy is refused and creates nothing.
  std::ifstream in(file, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string cut = Dir() + "/cut.dynamem";
  std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() - 7);
  const RunResult damaged = Remote(absl::StrCat("import --file ", cut, " --session broken"));
  EXPECT_EQ(damaged.exit_code, 2);
  EXPECT_THAT(damaged.err, StartsWith(absl::StrCat("dynamem import: ", cut, ": ")));
  EXPECT_EQ(std::count(damaged.err.begin(), damaged.err.end(), '\n'), 1) << damaged.err;
  EXPECT_THAT(Remote("sessions").out, Not(HasSubstr("broken")));
}

// Transitions of the pendulum under random actions, as the CSV that `import --csv` reads.
std::string PendulumTransitions(int n) {
  const PendulumDynamics dynamics = *PendulumDynamics::Create();
  const PendulumTask task = *PendulumTask::Create();
  SimulatedEnvironment environment = *SimulatedEnvironment::Create(dynamics, task);
  std::mt19937_64 rng(7);
  std::string text = "theta,omega,action,reward,next_theta,next_omega,terminal\n";
  (void)environment.Reset(rng);
  for (int i = 0; i < n; ++i) {
    const std::vector<double> state(environment.state().begin(), environment.state().end());
    const int action = static_cast<int>(rng() % 3);
    const StepOutcome outcome = *environment.Step(action);
    absl::StrAppend(
        &text, CsvWriter::FormatCell(state[0], 17), ",", CsvWriter::FormatCell(state[1], 17), ",",
        action, ",", CsvWriter::FormatCell(outcome.reward, 17), ",",
        CsvWriter::FormatCell(environment.state()[0], 17), ",",
        CsvWriter::FormatCell(environment.state()[1], 17), ",", outcome.terminal ? 1 : 0, "\n");
    if (outcome.ended()) (void)environment.Reset(rng);
  }
  return text;
}

TEST_F(ClientCliTest, ImportCsvIngestsTransitionsOnce) {
  ASSERT_NO_FATAL_FAILURE(Train("logged", "sarsa", 1, Dir() + "/logged"));
  const std::string all = PendulumTransitions(250);
  const std::string csv = WriteFile("transitions.csv", all);
  const auto import = [&](const std::string& file, const std::string& client_id, int batch) {
    return Remote(absl::StrCat("import --csv ", file, " --session logged --client-id ", client_id,
                               " --batch ", batch));
  };
  const RunResult first = import(csv, "log1", 40);
  ASSERT_EQ(first.exit_code, 0) << first.err;
  EXPECT_THAT(first.out, HasSubstr("stored 250 of 250 transitions"));
  EXPECT_THAT(first.out, HasSubstr("7 batches"));
  const RunResult stats = Remote("stats --session logged --json");
  EXPECT_EQ(JsonNumber(stats.out, "ingested"), 250);
  // The same file under the same client id, in other batches: nothing is stored again.
  const RunResult again = import(csv, "log1", 64);
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_THAT(again.out, HasSubstr("stored 0 of 250 transitions"));
  EXPECT_THAT(again.out, HasSubstr("the first 250 rows were taken before"));
  EXPECT_EQ(JsonNumber(Remote("stats --session logged --json").out, "ingested"), 250);
  // Where the importer's numbering stands: batches are numbered by their last row, all durable.
  const RunResult numbering = Remote("stats --session logged --client-id log1 --json");
  ASSERT_EQ(numbering.exit_code, 0) << numbering.err;
  EXPECT_EQ(JsonNumber(numbering.out, "ingest_last_sequence"), 250);
  EXPECT_EQ(JsonNumber(numbering.out, "ingest_durable_sequence"), 250);
  EXPECT_EQ(JsonNumber(numbering.out, "control_last_step"), 0);

  // An import that stopped part way (here: a file of the first 130 rows) goes on after the rows
  // taken when run again, with any batch size; a longer file under an id is refused.
  size_t cut = 0;
  for (int line = 0; line <= 130; ++line) cut = all.find('\n', cut) + 1;
  const std::string part = WriteFile("part.csv", all.substr(0, cut));
  const RunResult first_part = import(part, "log2", 40);
  ASSERT_EQ(first_part.exit_code, 0) << first_part.err;
  EXPECT_THAT(first_part.out, HasSubstr("stored 130 of 130 transitions"));
  const RunResult rest = import(csv, "log2", 64);
  ASSERT_EQ(rest.exit_code, 0) << rest.err;
  EXPECT_THAT(rest.out, HasSubstr("stored 120 of 250 transitions"));
  EXPECT_THAT(rest.out, HasSubstr("2 batches; the first 130 rows were taken before"));
  EXPECT_EQ(JsonNumber(Remote("stats --session logged --json").out, "ingested"), 500);
  ExpectCliError(import(part, "log2", 1000),
                 absl::StrCat("dynamem import: ", part,
                              ": client id log2 has given session logged 250 rows, more than the "
                              "file's 130: it imported another file"));
}

TEST_F(ClientCliTest, BadTrainFlagsAreOneLineWithExitCode2) {
  ExpectCliError(Remote("train --env pendulum --algo ps --session x --frobnicate"),
                 "dynamem train: unknown flag --frobnicate (see dynamem train --help)");
  ExpectCliError(Remote("train --env cartpole --algo ps --session x"),
                 "dynamem train: --env: must be pendulum or two-link, got 'cartpole'");
  ExpectCliError(Remote("train --algo td --session x"),
                 "dynamem train: --algo: agent kind must be one of sarsa, qlearning, dyna, ps, "
                 "ladyna, dyna-exact; got 'td'");
  ExpectCliError(Remote("train --algo dyna-exact --session x"),
                 "dynamem train: --algo dyna-exact plans with the simulator itself, which the "
                 "server does not have; use sarsa, qlearning, dyna, ps or ladyna");
  ExpectCliError(Remote("train --algo ps --session x --limit loose"),
                 "dynamem train: --limit: interval limit must be one of tight, resolution, "
                 "tile, none; got 'loose'");
  ExpectCliError(Remote("train --algo ps"), "dynamem train: missing required flag --session");
}

TEST_F(ClientCliTest, ADaemonThatCannotBeReachedIsOneLineWithExitCode2) {
  const int closed = FreeLoopbackPort();
  ExpectCliError(
      Dynamem(absl::StrCat("stats --session target --timeout 0.5 --server 127.0.0.1:", closed)),
      absl::StrCat("dynamem stats: cannot connect to dynamemd at 127.0.0.1:", closed,
                   " within 500ms"));
  ExpectCliError(Dynamem(absl::StrCat("train --algo ps --session x --timeout 0.5 --server "
                                      "127.0.0.1:",
                                      closed)),
                 absl::StrCat("dynamem train: cannot connect to dynamemd at 127.0.0.1:", closed,
                              " within 500ms"));
}

TEST_F(ClientCliTest, AnUnknownSessionIsOneLineWithExitCode2) {
  const RunResult unknown = Remote("stats --session nosuch");
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_THAT(unknown.err, StartsWith("dynamem stats: "));
  EXPECT_THAT(unknown.err, HasSubstr("nosuch"));
  EXPECT_EQ(std::count(unknown.err.begin(), unknown.err.end(), '\n'), 1) << unknown.err;
}

// A file or a state the session cannot take names the line and column, or the dimensions.
TEST_F(ClientCliTest, BadCsvRowsAndStatesAreOneLineWithExitCode2) {
  ASSERT_NO_FATAL_FAILURE(Train("target", "sarsa", 1, Dir() + "/target"));
  const std::string bad_action = WriteFile(
      "bad_action.csv",
      "theta,omega,action,reward,next_theta,next_omega,terminal\n0,0,1,-1,0,0,0\n0,0,7,-1,0,0,0\n");
  ExpectCliError(Remote(absl::StrCat("import --csv ", bad_action, " --session target")),
                 absl::StrCat("dynamem import: ", bad_action,
                              ": line 3, column 3 (action): 7 is not an action index in [0, 3)"));
  const std::string bad_cell = WriteFile(
      "bad_cell.csv", "theta,omega,action,reward,next_theta,next_omega,terminal\n0,0,1,-1,0,x,0\n");
  ExpectCliError(Remote(absl::StrCat("import --csv ", bad_cell, " --session target")),
                 absl::StrCat("dynamem import: ", bad_cell,
                              ": line 2, column 6 (next_omega): 'x' is not a finite number"));
  const std::string bad_terminal =
      WriteFile("bad_terminal.csv",
                "theta,omega,action,reward,next_theta,next_omega,terminal\n0,0,1,-1,0,0,0.5\n");
  ExpectCliError(Remote(absl::StrCat("import --csv ", bad_terminal, " --session target")),
                 absl::StrCat("dynamem import: ", bad_terminal,
                              ": line 2, column 7 (terminal): 0.5 is not 0 or 1"));
  const std::string bad_header = WriteFile("bad_header.csv", "theta,omega,reward\n0,0,1\n");
  ExpectCliError(Remote(absl::StrCat("import --csv ", bad_header, " --session target")),
                 absl::StrCat("dynamem import: ", bad_header,
                              ": line 1, column 3 is 'reward', expected 'action' (the header for "
                              "session target: "
                              "theta,omega,action,reward,next_theta,next_omega,terminal)"));
  const std::string bad_query = WriteFile("bad_query.csv", "theta,omega,action\n0,0,1\n1,2,3\n");
  ExpectCliError(Remote(absl::StrCat("predict --session target --queries ", bad_query)),
                 absl::StrCat("dynamem predict: ", bad_query,
                              ": line 3, column 3 (action): 3 is not an action index in [0, 3)"));
  ExpectCliError(Remote("predict --session target --state 1,2,3 --action 0"),
                 "dynamem predict: --state has 3 values, session target has 2 state dimensions "
                 "(theta, omega)");
  ExpectCliError(Remote("predict --session target --state 1,2"),
                 "dynamem predict: --state needs --action");
  // The daemon took all of it: it still answers.
  EXPECT_EQ(Remote("stats --session target").exit_code, 0);
}

TEST_F(ClientCliTest, FlagsMissingOrInConflictAreOneLineWithExitCode2) {
  ExpectCliError(Remote("predict --session target --memory m.csv --state 1,2 --action 0"),
                 "dynamem predict: --memory is for a local --memory; with --session the "
                 "session's model answers");
  ExpectCliError(Remote("predict --queries q.csv"),
                 "dynamem predict: --server asks a session: give --session NAME");
  ExpectCliError(Remote("snapshot restore --name s"),
                 "dynamem snapshot restore: give exactly one of --new-session and --replace");
  ExpectCliError(Remote("import --session target"),
                 "dynamem import: give exactly one of --csv and --file");
  const std::string not_export = WriteFile("not_export.dynamem", "hello");
  ExpectCliError(Remote(absl::StrCat("import --file ", not_export)),
                 absl::StrCat("dynamem import: ", not_export,
                              ": not a dynamem export file (no DYNAMEM magic at its start)"));
  ExpectCliError(Dynamem("snapshot frobnicate"),
                 "dynamem snapshot: unknown command 'frobnicate' (commands: create, list, "
                 "restore, delete)");
}

TEST_F(ClientCliTest, EveryRemoteCommandHasHelp) {
  for (const char* command :
       {"train", "sessions", "stats", "leadin", "snapshot create", "snapshot list",
        "snapshot restore", "snapshot delete", "export", "import", "predict"}) {
    const RunResult run = Dynamem(absl::StrCat(command, " --help"));
    EXPECT_EQ(run.exit_code, 0) << command;
    EXPECT_THAT(run.out, StartsWith(absl::StrCat("usage: dynamem ", command))) << command;
    EXPECT_THAT(run.out, HasSubstr("--server")) << command;
  }
  EXPECT_THAT(Dynamem("snapshot").out, HasSubstr("restore"));
}

}  // namespace
}  // namespace dynamem
