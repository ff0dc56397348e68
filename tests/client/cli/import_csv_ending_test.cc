// `dynamem import --csv` carries how an episode ended: a file whose last column is `ending`
// (0 not said, 1 goal, 2 failure) gives each transition its ending, which the session's log
// keeps (read back from `dynamem export`'s file); a file without the column imports as before,
// with no ending said; a bad ending is one error line naming the line and the column, and
// nothing of that file is stored. Against the real dynamemd and the real `dynamem` binary.
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/session_file.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/remote_testing.h"

namespace dynamem {
namespace {

using ::dynamem::testing::ExpectCliError;
using ::dynamem::testing::JsonNumber;
using ::dynamem::testing::RunResult;
using ::testing::HasSubstr;

class ImportCsvEndingTest : public ::dynamem::testing::RemoteTest {
 protected:
  std::string WriteFile(const std::string& name, const std::string& text) const {
    const std::string path = Dir() + "/" + name;
    std::ofstream(path) << text;
    return path;
  }
  RunResult Import(const std::string& file) const {
    return Remote(absl::StrCat("import --csv ", file, " --session logged"));
  }
  // The logged transitions of session `logged`, read from its export file.
  std::vector<v1::Transition> Logged() const {
    const std::string file = Dir() + "/logged.export";
    const RunResult exported = Remote(absl::StrCat("export --session logged --out ", file));
    EXPECT_EQ(exported.exit_code, 0) << exported.err;
    std::vector<v1::Transition> transitions;
    absl::StatusOr<std::unique_ptr<SessionFileReader>> reader = SessionFileReader::Open(file);
    EXPECT_TRUE(reader.ok()) << reader.status();
    if (!reader.ok()) return transitions;
    v1::SessionChunk chunk;
    for (absl::StatusOr<bool> more = (*reader)->Next(&chunk); more.ok() && *more;
         more = (*reader)->Next(&chunk)) {
      for (const v1::Transition& t : chunk.transitions().transitions()) transitions.push_back(t);
    }
    return transitions;
  }
  // The ending of the logged transition from state (theta, 0), or -1 when none starts there.
  static int EndingFrom(const std::vector<v1::Transition>& logged, double theta) {
    for (const v1::Transition& t : logged) {
      if (t.state(0) == theta && t.state(1) == 0.0) return t.ending();
    }
    return -1;
  }
};

TEST_F(ImportCsvEndingTest, EndingColumnReachesTheLog) {
  ASSERT_NO_FATAL_FAILURE(Train("logged", "sarsa", 1, Dir() + "/logged"));
  const double before = *JsonNumber(Remote("stats --session logged --json").out, "ingested");
  const std::string header = "theta,omega,action,reward,next_theta,next_omega,terminal";
  const std::string with = WriteFile(
      "with_ending.csv",
      absl::StrCat(header, ",ending\n", "0.25,0,1,-1,0.26,0.1,0,0\n", "0.5,0,1,-1,0.51,0.1,1,1\n",
                   "0.75,0,1,-1,0.76,0.1,1,2\n", "1.25,0,1,-1,1.26,0.1,1,0\n"));
  const RunResult imported = Import(with);
  ASSERT_EQ(imported.exit_code, 0) << imported.err;
  EXPECT_THAT(imported.out, HasSubstr("stored 4 of 4 transitions"));
  const std::string without =
      WriteFile("without_ending.csv", absl::StrCat(header, "\n", "1,0,1,-1,1.01,0.1,1\n"));
  const RunResult old_format = Import(without);
  ASSERT_EQ(old_format.exit_code, 0) << old_format.err;
  EXPECT_EQ(*JsonNumber(Remote("stats --session logged --json").out, "ingested"), before + 5);

  const std::vector<v1::Transition> logged = Logged();
  EXPECT_EQ(EndingFrom(logged, 0.25), v1::ENDING_UNSPECIFIED);
  EXPECT_EQ(EndingFrom(logged, 0.5), v1::ENDING_GOAL);
  EXPECT_EQ(EndingFrom(logged, 0.75), v1::ENDING_FAILURE);
  EXPECT_EQ(EndingFrom(logged, 1.25), v1::ENDING_UNSPECIFIED);
  EXPECT_EQ(EndingFrom(logged, 1.0), v1::ENDING_UNSPECIFIED);

  const std::string unknown =
      WriteFile("unknown_ending.csv", absl::StrCat(header, ",ending\n1.5,0,1,-1,1.51,0.1,1,3\n"));
  ExpectCliError(Import(unknown),
                 absl::StrCat("dynamem import: ", unknown,
                              ": line 2, column 8 (ending): 3 is not 0 (not said), 1 (goal) or 2 "
                              "(failure)"));
  const std::string not_ended =
      WriteFile("not_ended.csv", absl::StrCat(header,
                                              ",ending\n1.5,0,1,-1,1.51,0.1,0,0\n"
                                              "1.75,0,1,-1,1.76,0.1,0,2\n"));
  ExpectCliError(Import(not_ended),
                 absl::StrCat("dynamem import: ", not_ended,
                              ": line 3, column 8 (ending): 2 says how an episode ended, but "
                              "terminal is 0"));
  const std::string extra =
      WriteFile("extra_column.csv", absl::StrCat(header, ",why\n1.5,0,1,-1,1.51,0.1,1,2\n"));
  ExpectCliError(Import(extra),
                 absl::StrCat("dynamem import: ", extra, ": line 1 has 8 columns, expected 7 (",
                              header, ") or 8 with ending last"));
  EXPECT_EQ(*JsonNumber(Remote("stats --session logged --json").out, "ingested"), before + 5);
}

}  // namespace
}  // namespace dynamem
