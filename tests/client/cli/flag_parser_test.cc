#include "client/cli/flag_parser.h"

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using ::testing::HasSubstr;

struct Flags {
  std::string memory;
  int k = 5;
  double confidence = 0.95;
  uint64_t seed = 1;
  bool outliers = false;
};

absl::Status Parse(const std::vector<std::string>& args, Flags* f, FlagParser* parser = nullptr) {
  FlagParser local("dynamem predict", "[flags]", "Predicts.");
  FlagParser& p = parser ? *parser : local;
  p.AddString("memory", &f->memory, "memory CSV", /*required=*/true);
  p.AddInt("k", &f->k, "neighbours", NumericRange::AtLeast(1));
  p.AddDouble("confidence", &f->confidence, "level", NumericRange::Open(0.0, 1.0));
  p.AddUint64("seed", &f->seed, "seed");
  p.AddBool("outliers", &f->outliers, "PRESS");
  return p.Parse(args);
}

TEST(FlagParserTest, ParsesBothFormsAndKeepsDefaults) {
  Flags f;
  ASSERT_TRUE(Parse({"--memory", "m.csv", "--k=7", "--outliers"}, &f).ok());
  EXPECT_EQ(f.memory, "m.csv");
  EXPECT_EQ(f.k, 7);
  EXPECT_TRUE(f.outliers);
  EXPECT_EQ(f.confidence, 0.95);
  EXPECT_EQ(f.seed, 1u);
  Flags g;
  ASSERT_TRUE(Parse({"--memory=x", "--confidence", "0.5", "--seed", "18446744073709551615",
                     "--outliers=false"},
                    &g)
                  .ok());
  EXPECT_EQ(g.confidence, 0.5);
  EXPECT_EQ(g.seed, 18446744073709551615u);
  EXPECT_FALSE(g.outliers);
}

struct BadCase {
  std::vector<std::string> args;
  const char* message;
};

class FlagErrorTest : public ::testing::TestWithParam<BadCase> {};

TEST_P(FlagErrorTest, OneLineNamingTheFlag) {
  Flags f;
  const absl::Status s = Parse(GetParam().args, &f);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), GetParam().message);
}

INSTANTIATE_TEST_SUITE_P(
    Errors, FlagErrorTest,
    ::testing::Values(
        BadCase{{"--memory", "m", "--kk", "3"}, "unknown flag --kk (see dynamem predict --help)"},
        BadCase{{"--memory"}, "--memory needs a value"},
        BadCase{{"--memory", "m", "--k", "x"}, "--k: 'x' is not an integer"},
        BadCase{{"--memory", "m", "--k", "2.5"}, "--k: '2.5' is not an integer"},
        BadCase{{"--memory", "m", "--k", "0"}, "--k: must be >= 1, got 0"},
        BadCase{{"--memory", "m", "--confidence", "1"}, "--confidence: must be in (0, 1), got 1"},
        BadCase{{"--memory", "m", "--confidence", "nan"},
                "--confidence: 'nan' is not a finite number"},
        BadCase{{"--memory", "m", "--seed", "-1"}, "--seed: '-1' is not a non-negative integer"},
        BadCase{{"--memory", "m", "--outliers=maybe"},
                "--outliers: 'maybe' is not true, false, 1 or 0"},
        BadCase{{"--memory", "m", "--k", "3", "--k", "4"}, "--k given twice"},
        BadCase{{"--memory", "m", "extra"},
                "unexpected argument 'extra' (flags are --name VALUE; see dynamem predict "
                "--help)"},
        BadCase{{"--k", "3"}, "missing required flag --memory"}));

TEST(FlagParserTest, HelpStopsParsingAndListsDefaults) {
  Flags f;
  FlagParser parser("dynamem predict", "[flags]", "Predicts.");
  ASSERT_TRUE(Parse({"--help"}, &f, &parser).ok());
  EXPECT_TRUE(parser.help_requested());
  const std::string help = parser.Help();
  EXPECT_THAT(help, HasSubstr("usage: dynamem predict [flags]"));
  EXPECT_THAT(help, HasSubstr("--memory VALUE\n      memory CSV (required)"));
  EXPECT_THAT(help, HasSubstr("--k VALUE\n      neighbours (default 5)"));
  EXPECT_THAT(help, HasSubstr("--outliers\n      PRESS (default false)"));
}

enum class Side { kLeft, kRight };
absl::StatusOr<Side> ParseSide(absl::string_view text) {
  if (text == "left") return Side::kLeft;
  if (text == "right") return Side::kRight;
  return absl::InvalidArgumentError(absl::StrCat("must be left or right, got '", text, "'"));
}

TEST(FlagParserTest, ParsedFlagsTakeTheParsersValueAndError) {
  Side side = Side::kLeft;
  FlagParser parser("dynamem walk", "[--side left|right]", "Walks.");
  parser.AddParsed("side", &side, "left", ParseSide, "which side");
  ASSERT_TRUE(parser.Parse({"--side=right"}).ok());
  EXPECT_EQ(side, Side::kRight);
  EXPECT_THAT(parser.Help(), HasSubstr("--side VALUE\n      which side (default \"left\")"));

  FlagParser bad("dynamem walk", "[--side left|right]", "Walks.");
  bad.AddParsed("side", &side, "left", ParseSide, "which side");
  EXPECT_EQ(bad.Parse({"--side", "up"}).message(), "--side: must be left or right, got 'up'");
  EXPECT_EQ(side, Side::kRight);  // unchanged by the failed parse
}

}  // namespace
}  // namespace dynamem
