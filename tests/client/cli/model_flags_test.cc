#include "client/cli/model_flags.h"

#include <cmath>

#include "gtest/gtest.h"

namespace dynamem {
namespace {

CsvTable Table() {
  absl::StatusOr<CsvTable> t =
      ParseCsv("theta,omega,u,next_theta,next_omega,extra\n0,0,0,0,0,0\n", "t.csv");
  EXPECT_TRUE(t.ok());
  return *t;
}

absl::StatusOr<ModelSetup> MakeSetup(const std::string& periodic, int k = 5,
                                     const std::string& norm = "l1") {
  ModelFlags flags;
  flags.k = k;
  flags.norm = norm;
  flags.periodic = periodic;
  return MakeModelSetup(flags, Table(), {0, 1, 2}, {3, 4});
}

TEST(ModelFlagsTest, PeriodicInputsAndOutputsByNameOrIndex) {
  absl::StatusOr<ModelSetup> s = MakeSetup("theta:2pi, 3:6.5:theta", 5, "l2");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->memory.input_dim, 3);
  EXPECT_EQ(s->memory.output_dim, 2);
  EXPECT_EQ(s->memory.metric.norm, Norm::kL2);
  ASSERT_EQ(s->memory.metric.periods.size(), 3u);
  EXPECT_DOUBLE_EQ(s->memory.metric.periods[0], 2 * M_PI);
  EXPECT_EQ(s->memory.metric.periods[1], 0.0);
  ASSERT_EQ(s->llr.periodic_outputs.size(), 1u);
  EXPECT_EQ(s->llr.periodic_outputs[0].output, 0);
  EXPECT_EQ(s->llr.periodic_outputs[0].period, 6.5);
  EXPECT_EQ(s->llr.periodic_outputs[0].reference_input, 0);
  EXPECT_EQ(s->output_periods, (std::vector<double>{6.5, 0.0}));
  EXPECT_EQ(s->llr.k, 5);
}

TEST(ModelFlagsTest, NoPeriodicLeavesTheMetricPlain) {
  absl::StatusOr<ModelSetup> s = MakeSetup("");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE(s->memory.metric.periods.empty());
  EXPECT_TRUE(s->llr.periodic_outputs.empty());
}

struct BadCase {
  const char* periodic;
  int k;
  const char* norm;
  const char* message;
};

class ModelFlagsErrorTest : public ::testing::TestWithParam<BadCase> {};

TEST_P(ModelFlagsErrorTest, NamesTheFlag) {
  const BadCase& c = GetParam();
  absl::StatusOr<ModelSetup> s = MakeSetup(c.periodic, c.k, c.norm);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().message(), c.message);
}

INSTANTIATE_TEST_SUITE_P(
    Errors, ModelFlagsErrorTest,
    ::testing::Values(
        BadCase{"", 5, "l3", "--norm: 'l3' is not l1, l2 or linf"},
        BadCase{"", 4, "l1",
                "--k 4 is too small for 3 inputs: local linear regression needs K >= inputs + 2 "
                "= 5"},
        BadCase{"theta", 5, "l1", "--periodic: entry 'theta' must be COL:PERIOD or COL:PERIOD:REF"},
        BadCase{"phi:1", 5, "l1",
                "--periodic: 'phi' is not a column of t.csv (columns: theta, omega, u, "
                "next_theta, next_omega, extra)"},
        BadCase{"6:1", 5, "l1",
                "--periodic: column index 6 is out of range: t.csv has 6 columns (0-based)"},
        BadCase{"theta:-1", 5, "l1",
                "--periodic: period '-1' in 'theta:-1' must be a number > 0 (or like 2pi)"},
        BadCase{"theta:xpi", 5, "l1",
                "--periodic: period 'xpi' in 'theta:xpi' must be a number > 0 (or like 2pi)"},
        BadCase{"theta:1,0:2", 5, "l1", "--periodic: column 'theta' is given twice"},
        BadCase{"extra:1", 5, "l1",
                "--periodic: column 'extra' is neither an input nor an output of the model"},
        BadCase{"theta:1:omega", 5, "l1",
                "--periodic: 'theta:1:omega': REF is only for output columns, 'theta' is an "
                "input"},
        BadCase{"next_theta:1:next_omega", 5, "l1",
                "--periodic: reference 'next_omega' in 'next_theta:1:next_omega' is not an input "
                "column"}));

}  // namespace
}  // namespace dynamem
