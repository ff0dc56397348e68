// End-to-end runs of the real `dynamem` binary (its path comes from CMake as DYNAMEM_BINARY).
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/cli/csv.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/run_dynamem.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

using ::dynamem::testing::RunResult;
using ::dynamem::testing::Slurp;

std::string Dir() { return ::dynamem::testing::TestDir("dynamem_cli_test"); }

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = Dir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

RunResult Dynamem(const std::string& args) { return ::dynamem::testing::RunDynamem(Dir(), args); }

// One error line on stderr, exit status 2, nothing on stdout.
void ExpectError(const RunResult& run, const std::string& message) {
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_EQ(run.err, message + "\n");
  EXPECT_EQ(run.out, "");
}

// y = 2 a - 3 b + 1 and z = a + b: exactly linear, so LLR must reproduce it at any query.
std::string LinearMemory() {
  std::string text = "a,b,y,z\n";
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) {
      const double a = i * 0.5, b = j * 0.25 - (i % 2) * 0.1;
      absl::StrAppend(&text, a, ",", b, ",", 2 * a - 3 * b + 1, ",", a + b, "\n");
    }
  }
  return text;
}

TEST(DynamemCliTest, PredictReproducesALinearFunction) {
  const std::string memory = WriteFile("linear.csv", LinearMemory());
  const std::string queries = WriteFile("q.csv", "a,b\n1.3,0.6\n0.2,1.1\n2.4,-0.05\n");
  const RunResult run = Dynamem(
      absl::StrCat("predict --memory ", memory, " --queries ", queries, " --inputs 2 --k 8"));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(run.err, "");
  absl::StatusOr<CsvTable> out = ParseCsv(run.out, "stdout");
  ASSERT_TRUE(out.ok()) << out.status() << "\n" << run.out;
  EXPECT_EQ(out->header,
            (std::vector<std::string>{"pred_y", "pi_y", "pred_z", "pi_z", "k", "accepted"}));
  const double q[3][2] = {{1.3, 0.6}, {0.2, 1.1}, {2.4, -0.05}};
  ASSERT_EQ(out->rows.size(), 3u);
  for (int r = 0; r < 3; ++r) {
    const std::vector<double>& row = out->rows[r];
    EXPECT_NEAR(row[0], 2 * q[r][0] - 3 * q[r][1] + 1, 1e-8) << "row " << r;
    EXPECT_NEAR(row[2], q[r][0] + q[r][1], 1e-8) << "row " << r;
    EXPECT_NEAR(row[1], 0.0, 1e-6);  // no residual, no interval
    EXPECT_NEAR(row[3], 0.0, 1e-6);
    EXPECT_EQ(row[4], 8);
    EXPECT_EQ(row[5], 1);
  }
}

TEST(DynamemCliTest, PredictErrorsAreOneLineWithExitCode2) {
  const std::string memory = WriteFile("linear.csv", LinearMemory());
  const std::string queries = WriteFile("q.csv", "a,b\n1,2\n");
  const std::string ragged = WriteFile("ragged.csv", "a,b,y\n1,2,3\n4,5\n");
  const std::string text = WriteFile("text.csv", "a,b,y\n1,2,3\n4,five,6\n");
  const std::string bad_q = WriteFile("bad_q.csv", "a,c\n1,2\n");
  const std::string bad_cell = WriteFile("bad_cell.csv", "a,b\n1,2\n3,x\n");
  const std::string tiny = WriteFile("tiny.csv", "a,y\n0,1\n1,2\n2,3\n");
  const std::string flags = absl::StrCat(" --queries ", queries, " --inputs 2");
  const std::string missing = Dir() + "/missing.csv";

  ExpectError(Dynamem(absl::StrCat("predict --memory ", missing, flags)),
              absl::StrCat("dynamem predict: ", missing,
                           ": cannot open: No such file or "
                           "directory"));
  ExpectError(Dynamem(absl::StrCat("predict --memory ", ragged, flags)),
              absl::StrCat("dynamem predict: ", ragged, ": line 3 has 2 cells, the header has 3"));
  ExpectError(Dynamem(absl::StrCat("predict --memory ", text, flags)),
              absl::StrCat("dynamem predict: ", text,
                           ": line 3, column 2 (b): 'five' is not a finite number"));
  ExpectError(
      Dynamem(absl::StrCat("predict --memory ", memory, " --queries ", queries, " --inputs 4")),
      absl::StrCat("dynamem predict: --inputs must be in [1, 3] for ", memory,
                   " (4 columns, at least one of them an output), got 4"));
  ExpectError(Dynamem(absl::StrCat("predict --memory ", memory, flags, " --inputs 0")),
              "dynamem predict: --inputs given twice");
  ExpectError(
      Dynamem(absl::StrCat("predict --memory ", memory, " --queries ", queries, " --inputs 0")),
      "dynamem predict: --inputs: must be >= 1, got 0");
  ExpectError(
      Dynamem(absl::StrCat("predict --memory ", tiny, " --queries ", tiny, " --inputs 1 --k 4")),
      absl::StrCat("dynamem predict: --k 4 is larger than the memory: ", tiny, " has 3 data rows"));
  ExpectError(Dynamem(absl::StrCat("predict --memory ", memory, flags, " --k 3")),
              "dynamem predict: --k 3 is too small for 2 inputs: local linear regression needs "
              "K >= inputs + 2 = 4");
  ExpectError(Dynamem(absl::StrCat("predict --memory ", memory, flags, " --norm l7")),
              "dynamem predict: --norm: 'l7' is not l1, l2 or linf");
  ExpectError(Dynamem(absl::StrCat("predict --memory ", memory, flags, " --confidence 1.5")),
              "dynamem predict: --confidence: must be in (0, 1), got 1.5");
  ExpectError(Dynamem(absl::StrCat("predict --memory ", memory, flags, " --frobnicate")),
              "dynamem predict: unknown flag --frobnicate (see dynamem predict --help)");
  ExpectError(Dynamem(absl::StrCat("predict --memory ", memory, flags, " --periodic q:1")),
              absl::StrCat("dynamem predict: --periodic: 'q' is not a column of ", memory,
                           " (columns: a, b, y, z)"));
  ExpectError(
      Dynamem(absl::StrCat("predict --memory ", memory, " --queries ", bad_q, " --inputs 2")),
      absl::StrCat("dynamem predict: ", bad_q,
                   ": line 1, column 2 is 'c', expected 'b' "
                   "(the query header must name the input columns of ",
                   memory, ", in order)"));
  ExpectError(
      Dynamem(absl::StrCat("predict --memory ", memory, " --queries ", bad_cell, " --inputs 2")),
      absl::StrCat("dynamem predict: ", bad_cell,
                   ": line 3, column 2 (b): 'x' is not a finite number"));
  ExpectError(Dynamem("predict --queries q.csv --inputs 2"),
              "dynamem predict: missing required flag --memory");
  ExpectError(Dynamem("frobnicate"),
              "dynamem: unknown command 'frobnicate' (commands: lab, predict, train, "
              "sessions, stats, leadin, snapshot, export, import, repair, rebalance, backup)");
  ExpectError(Dynamem("lab frobnicate"),
              "dynamem lab: unknown command 'frobnicate' (commands: "
              "llr-1d, two-link, model-study, pendulum, pendulum-probe)");
}

TEST(DynamemCliTest, EveryCommandHasHelp) {
  for (const char* command :
       {"predict", "lab llr-1d", "lab two-link", "lab model-study", "lab pendulum"}) {
    const RunResult run = Dynamem(absl::StrCat(command, " --help"));
    EXPECT_EQ(run.exit_code, 0) << command;
    EXPECT_THAT(run.out, StartsWith(absl::StrCat("usage: dynamem ", command))) << command;
  }
  EXPECT_THAT(Dynamem("").out, HasSubstr("predict"));
  EXPECT_THAT(Dynamem("lab").out, HasSubstr("model-study"));
}

TEST(DynamemCliTest, ModelStudyOnTwoLinkTransitionsMatchesTheLab) {
  // The lab writes its transitions; model-study on that file, with the same model settings,
  // must reproduce the lab's own stream (row for row, the growing part) and its RMS table.
  const std::string lab = Dir() + "/two-link";
  const RunResult two_link =
      Dynamem(absl::StrCat("lab two-link --samples 300 --no-plots --out ", lab));
  ASSERT_EQ(two_link.exit_code, 0) << two_link.err;
  EXPECT_THAT(two_link.out, HasSubstr(absl::StrCat("wrote ", lab, "/rms_vs_memory.csv")));
  const std::string study = Dir() + "/study";
  const RunResult run = Dynamem(absl::StrCat(
      "lab model-study --data ", lab, "/transitions.csv",
      " --inputs theta1,theta2,omega1,omega2,u1,u2",
      " --outputs next_theta1,next_theta2,next_omega1,next_omega2 --k 10",
      " --periodic theta1:2pi,theta2:2pi,next_theta1:2pi:theta1,next_theta2:2pi:theta2",
      " --no-plots --out ", study));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  // Compared as text: rows predicted before the memory holds K samples have nan cells.
  const std::vector<std::string> expected =
      absl::StrSplit(Slurp(lab + "/stream.csv"), '\n', absl::SkipEmpty());
  const std::vector<std::string> actual =
      absl::StrSplit(Slurp(study + "/stream.csv"), '\n', absl::SkipEmpty());
  ASSERT_EQ(expected.size(), 301u);  // header and the 300 rows of the growing memory
  ASSERT_EQ(actual.size(), 401u);    // plus the lab's 100 validation rows, here streamed
  for (size_t r = 0; r < expected.size(); ++r) EXPECT_EQ(expected[r], actual[r]) << "line " << r;
  // LLR beats the nearest neighbour already at a few hundred samples.
  absl::StatusOr<CsvTable> rms = ReadCsv(study + "/rms_vs_memory.csv");
  ASSERT_TRUE(rms.ok());
  const int nearest = rms->ColumnIndex("rms_nearest"), llr = rms->ColumnIndex("rms_llr");
  EXPECT_LT(rms->rows.back()[llr], rms->rows.back()[nearest]);
}

TEST(DynamemCliTest, LabLlr1dWritesItsTables) {
  const std::string out = Dir() + "/llr-1d";
  const RunResult run = Dynamem(absl::StrCat("lab llr-1d --no-plots --out ", out));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  for (const char* name :
       {"fig_3_6.csv", "fig_3_7.csv", "fig_3_7_data.csv", "fig_3_9.csv", "fig_3_10.csv"}) {
    EXPECT_THAT(run.out, HasSubstr(absl::StrCat("wrote ", out, "/", name)));
  }
  absl::StatusOr<CsvTable> fig36 = ReadCsv(out + "/fig_3_6.csv");
  ASSERT_TRUE(fig36.ok());
  EXPECT_EQ(fig36->rows.size(), 101u);
  EXPECT_EQ(fig36->rows.back()[0], 1.0);
}

TEST(DynamemCliTest, LabFlagErrors) {
  ExpectError(Dynamem("lab two-link --samples 10"),
              "dynamem lab two-link: --samples: must be >= 100, got 10");
  ExpectError(Dynamem("lab model-study --data x.csv --inputs a"),
              "dynamem lab model-study: missing required flag --outputs");
  const std::string data = WriteFile("d.csv", "a,b\n1,2\n");
  ExpectError(
      Dynamem(absl::StrCat("lab model-study --data ", data, " --inputs a --outputs a --no-plots")),
      "dynamem lab model-study: --outputs: column 'a' is also listed in --inputs");
}

}  // namespace
}  // namespace dynamem
