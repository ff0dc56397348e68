// End-to-end runs of `dynamem lab pendulum` (the real binary, path from CMake as DYNAMEM_BINARY):
// the curves file's form, its independence of --jobs and of the number of runs, the learning
// time axis of curve_stats.csv recomputed from curves.csv, and the flag errors.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/run_dynamem.h"

namespace dynamem {
namespace {

using ::testing::EndsWith;
using ::testing::HasSubstr;
using ::testing::StartsWith;

using ::dynamem::testing::RunResult;
using ::dynamem::testing::Slurp;

std::string Dir() { return ::dynamem::testing::TestDir("lab_pendulum_test"); }

RunResult Pendulum(const std::string& args) {
  return ::dynamem::testing::RunDynamem(Dir(), absl::StrCat("lab pendulum ", args));
}

std::vector<std::vector<std::string>> ReadRows(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  for (absl::string_view line : absl::StrSplit(Slurp(path), '\n', absl::SkipEmpty())) {
    rows.push_back(absl::StrSplit(line, ','));
  }
  return rows;
}

constexpr char kHeader[] =
    "algo,limit,run,trial,reward,steps,real_updates,model_updates,discarded,reached_goal";

TEST(LabPendulumTest, SarsaWritesOneRowPerRunAndTrial) {
  const std::string out = Dir() + "/sarsa";
  const RunResult run =
      Pendulum(absl::StrCat("--algos sarsa --runs 2 --trials 20 --jobs 2 --no-plots --out ", out));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr(absl::StrCat("wrote ", out, "/curves.csv")));
  EXPECT_THAT(run.err, HasSubstr("2/2 runs"));  // the progress bar's last state
  const std::vector<std::vector<std::string>> rows = ReadRows(out + "/curves.csv");
  ASSERT_EQ(rows.size(), 41u);
  EXPECT_EQ(absl::StrJoin(rows[0], ","), kHeader);
  for (size_t i = 1; i < rows.size(); ++i) {
    const std::vector<std::string>& row = rows[i];
    ASSERT_EQ(row.size(), 10u) << i;
    EXPECT_EQ(row[0], "sarsa");
    EXPECT_EQ(row[1], "");  // SARSA has no interval limit
    EXPECT_EQ(row[2], absl::StrCat((i - 1) / 20));
    EXPECT_EQ(row[3], absl::StrCat((i - 1) % 20));
    const int steps = std::stoi(row[5]);
    EXPECT_GE(steps, 1);
    EXPECT_LE(steps, 100);
    // SARSA learns once per real step and never from a model; a trial that misses the goal
    // runs into the step limit.
    EXPECT_EQ(row[6], row[5]);
    EXPECT_EQ(row[7], "0");
    EXPECT_EQ(row[8], "0");
    if (row[9] == "0") {
      EXPECT_EQ(steps, 100);
    }
    EXPECT_LT(std::stod(row[4]), 0.0);  // the LQR reward is never positive
  }
  for (const char* name : {"table-4-2.md", "table-4-3.md", "first-goal.md", "learning-speed.md"}) {
    EXPECT_THAT(Slurp(absl::StrCat(out, "/", name)), HasSubstr("| sarsa | - |")) << name;
  }
}

TEST(LabPendulumTest, LearningTimeIsTheMeanOfTheCumulativeSteps) {
  const std::string out = Dir() + "/time";
  ASSERT_EQ(Pendulum(absl::StrCat("--algos qlearning --runs 3 --trials 10 --no-plots --out ", out))
                .exit_code,
            0);
  const std::vector<std::vector<std::string>> curves = ReadRows(out + "/curves.csv");
  const std::vector<std::vector<std::string>> rows = ReadRows(out + "/curve_stats.csv");
  ASSERT_EQ(rows.size(), 11u);
  std::vector<double> cumulative(3, 0.0);
  for (int t = 0; t < 10; ++t) {
    double mean_steps = 0, mean_reward = 0;
    for (int r = 0; r < 3; ++r) {
      const std::vector<std::string>& row = curves[1 + r * 10 + t];
      cumulative[r] += std::stod(row[5]);
      mean_steps += cumulative[r] / 3;
      mean_reward += std::stod(row[4]) / 3;
    }
    EXPECT_NEAR(std::stod(rows[1 + t][3]), mean_steps * 0.03 / 60, 1e-9) << t;
    EXPECT_NEAR(std::stod(rows[1 + t][4]), mean_reward, 1e-6 * std::abs(mean_reward)) << t;
  }
}

// learning-speed.md's last column: the share of the last half's trials, over every run, that
// reached the goal (SARSA first reaches it after about 40 trials, so late trials do).
TEST(LabPendulumTest, LearningSpeedCountsTheLateTrialsReachingTheGoal) {
  const std::string out = Dir() + "/goal";
  ASSERT_EQ(Pendulum(absl::StrCat("--algos sarsa --runs 2 --trials 120 --no-plots --out ", out))
                .exit_code,
            0);
  const std::vector<std::vector<std::string>> curves = ReadRows(out + "/curves.csv");
  ASSERT_EQ(curves.size(), 1u + 2 * 120);
  int reached = 0;
  for (int r = 0; r < 2; ++r) {
    for (int t = 60; t < 120; ++t) reached += curves[1 + r * 120 + t][9] == "1";
  }
  ASSERT_GT(reached, 0);
  ASSERT_LT(reached, 120);
  std::ifstream speed(out + "/learning-speed.md");
  std::string header, rule, row;
  ASSERT_TRUE(std::getline(speed, header) && std::getline(speed, rule) && std::getline(speed, row));
  EXPECT_THAT(header, EndsWith("| Trials reaching the goal, last 50 % |"));
  EXPECT_THAT(row, EndsWith(absl::StrFormat("| %.1f %% |", 100.0 * reached / 120)));
}

// Run r's seed depends on --seed and r only: the curves do not change with --jobs, and the
// first run of a longer grid is the run of a shorter one.
TEST(LabPendulumTest, RunsAreDeterministicAcrossJobsAndRunCounts) {
  const std::string grid = "--algos sarsa,dyna --limits tile --trials 12 --no-plots --seed 7";
  const std::string one = Dir() + "/one", two = Dir() + "/two", single = Dir() + "/single";
  ASSERT_EQ(Pendulum(absl::StrCat(grid, " --runs 3 --jobs 1 --out ", one)).exit_code, 0);
  ASSERT_EQ(Pendulum(absl::StrCat(grid, " --runs 3 --jobs 2 --out ", two)).exit_code, 0);
  ASSERT_EQ(Pendulum(absl::StrCat(grid, " --runs 1 --jobs 2 --out ", single)).exit_code, 0);
  const std::string curves = Slurp(one + "/curves.csv");
  EXPECT_EQ(curves, Slurp(two + "/curves.csv"));
  EXPECT_EQ(Slurp(one + "/policy.csv"), Slurp(two + "/policy.csv"));
  EXPECT_EQ(Slurp(one + "/density.csv"), Slurp(two + "/density.csv"));
  const std::vector<std::vector<std::string>> rows = ReadRows(one + "/curves.csv");
  ASSERT_EQ(rows.size(), 1u + 2 * 3 * 12);
  std::map<std::string, std::string> run0;  // algo,limit,trial -> the rest, of run 0
  for (size_t i = 1; i < rows.size(); ++i) {
    if (rows[i][2] != "0") continue;
    run0[absl::StrCat(rows[i][0], ",", rows[i][1], ",", rows[i][3])] = absl::StrJoin(rows[i], ",");
  }
  const std::vector<std::vector<std::string>> single_rows = ReadRows(single + "/curves.csv");
  ASSERT_EQ(single_rows.size(), 1u + 2 * 12);
  bool dyna_planned = false;
  for (size_t i = 1; i < single_rows.size(); ++i) {
    const std::vector<std::string>& row = single_rows[i];
    EXPECT_EQ(run0[absl::StrCat(row[0], ",", row[1], ",", row[3])], absl::StrJoin(row, ","));
    if (row[0] == "dyna") {
      EXPECT_EQ(row[1], "tile");
      dyna_planned |= std::stoi(row[7]) + std::stoi(row[8]) > 0;
    }
  }
  EXPECT_TRUE(dyna_planned);  // Dyna asked its model something
  // Another seed, other curves.
  const std::string other = Dir() + "/other";
  ASSERT_EQ(Pendulum(absl::StrCat("--algos sarsa,dyna --limits tile --trials 12 --no-plots "
                                  "--seed 8 --runs 3 --out ",
                                  other))
                .exit_code,
            0);
  EXPECT_NE(Slurp(other + "/curves.csv"), curves);
}

// --planning is N_m: Dyna with the exact model (which never declines) makes N_m model updates per
// real step, and with N_m = 0 it is SARSA run for run (the same seeds, nothing planned).
TEST(LabPendulumTest, PlanningSetsTheModelTransitionsPerStep) {
  const std::string none = Dir() + "/none", two = Dir() + "/two";
  ASSERT_EQ(Pendulum(absl::StrCat("--algos sarsa,dyna-exact --planning 0 --runs 2 --trials 8 "
                                  "--no-plots --out ",
                                  none))
                .exit_code,
            0);
  const std::vector<std::vector<std::string>> rows = ReadRows(none + "/curves.csv");
  ASSERT_EQ(rows.size(), 1u + 2 * 2 * 8);
  for (size_t i = 1; i <= 16; ++i) {
    std::vector<std::string> sarsa = rows[i], dyna = rows[16 + i];
    ASSERT_EQ(sarsa[0], "sarsa");
    ASSERT_EQ(dyna[0], "dyna-exact");
    dyna[0] = "sarsa";
    EXPECT_EQ(absl::StrJoin(dyna, ","), absl::StrJoin(sarsa, ",")) << i;
  }
  ASSERT_EQ(
      Pendulum(absl::StrCat("--algos dyna-exact --planning 2 --runs 1 --trials 8 --no-plots --out ",
                            two))
          .exit_code,
      0);
  const std::vector<std::vector<std::string>> planned = ReadRows(two + "/curves.csv");
  ASSERT_EQ(planned.size(), 9u);
  for (size_t i = 1; i < planned.size(); ++i) {
    EXPECT_EQ(std::stoi(planned[i][7]), 2 * std::stoi(planned[i][5])) << i;
    EXPECT_EQ(planned[i][8], "0") << i;
  }
}

// One error line on stderr, exit status 2, nothing on stdout.
void ExpectError(const RunResult& run, const std::string& message) {
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_EQ(run.err, message + "\n");
  EXPECT_EQ(run.out, "");
}

TEST(LabPendulumTest, FlagErrorsNameTheFlag) {
  ExpectError(Pendulum("--runs 0"), "dynamem lab pendulum: --runs: must be >= 1, got 0");
  ExpectError(Pendulum("--trials -3"), "dynamem lab pendulum: --trials: must be >= 1, got -3");
  ExpectError(Pendulum("--jobs 0"), "dynamem lab pendulum: --jobs: must be >= 1, got 0");
  ExpectError(Pendulum("--planning -1"), "dynamem lab pendulum: --planning: must be >= 0, got -1");
  ExpectError(Pendulum("--alpha 0"), "dynamem lab pendulum: --alpha: must be in (0, 1], got 0");
  ExpectError(Pendulum("--q-init-low 2 --q-init-high 1"),
              "dynamem lab pendulum: --q-init-low, --q-init-high: must be finite with low <= "
              "high, got 2 and 1");
  ExpectError(Pendulum("--limits tight,tight"),
              "dynamem lab pendulum: --limits: 'tight' is listed twice");
  ExpectError(Pendulum("--algos sarsa,sarsa"),
              "dynamem lab pendulum: --algos: 'sarsa' is listed twice");
  for (const char* flag : {"algos", "limits"}) {
    const RunResult run = Pendulum(absl::StrCat("--", flag, " frobnicate"));
    EXPECT_EQ(run.exit_code, 2) << flag;
    EXPECT_EQ(run.out, "") << flag;
    EXPECT_THAT(run.err, StartsWith(absl::StrCat("dynamem lab pendulum: --", flag, ": ")));
    EXPECT_THAT(run.err, HasSubstr("frobnicate"));
    EXPECT_THAT(run.err, EndsWith("\n"));
    EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
  }
  const RunResult help = Pendulum("--help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_THAT(help.out, StartsWith("usage: dynamem lab pendulum"));
}

}  // namespace
}  // namespace dynamem
