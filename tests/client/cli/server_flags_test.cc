// The helpers of the CLI's session commands that need no server.
#include "client/cli/server_flags.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

TEST(StateNamesTest, AnUnnamedDimensionIsNamedAfterItsIndexUnlessTaken) {
  v1::SessionOptions options;
  for (const char* name : {"", "s0", "", "s2_", "omega"}) options.add_state()->set_name(name);
  EXPECT_THAT(StateNames(options), ElementsAre("s0_", "s0", "s2", "s2_", "omega"));
  options.mutable_state(3)->set_name("s2");
  EXPECT_THAT(StateNames(options), ElementsAre("s0_", "s0", "s2_", "s2", "omega"));
}

TEST(ParseNumberListTest, NamesTheFlagAndTheEntry) {
  absl::StatusOr<std::vector<double>> values = ParseNumberList("target", "0.5,-1,2");
  ASSERT_TRUE(values.ok()) << values.status();
  EXPECT_THAT(*values, ElementsAre(0.5, -1, 2));
  values = ParseNumberList("target", "0.5,nan");
  EXPECT_FALSE(values.ok());
  EXPECT_THAT(values.status().message(),
              HasSubstr("--target: entry 2 'nan' is not a finite number"));
}

}  // namespace
}  // namespace dynamem
