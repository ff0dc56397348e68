#include "client/cli/csv.h"

#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace dynamem {
namespace {

using ::testing::ElementsAre;

TEST(CsvTest, ParsesHeaderRowsSpacesCrlfAndBlankLines) {
  absl::StatusOr<CsvTable> t = ParseCsv("a, b ,c\r\n1,2,3\r\n\n -4.5 ,5e-1,6\n", "m.csv");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_THAT(t->header, ElementsAre("a", "b", "c"));
  ASSERT_EQ(t->rows.size(), 2u);
  EXPECT_THAT(t->rows[0], ElementsAre(1, 2, 3));
  EXPECT_THAT(t->rows[1], ElementsAre(-4.5, 0.5, 6));
  EXPECT_THAT(t->lines, ElementsAre(2, 4));
  EXPECT_EQ(t->ColumnIndex("b"), 1);
  EXPECT_EQ(t->ColumnIndex("z"), -1);
}

// RFC 4180 quoting: commas, doubled quotes and line breaks inside a quoted cell; a row that
// spans lines is named by its first line, and the next row by its own.
TEST(CsvTest, ParsesQuotedCells) {
  absl::StatusOr<CsvTable> t =
      ParseCsv("\"a,b\",\"say \"\"hi\"\"\", \"two\nlines\" \n\"1.5\",2,3\n\n4,5,6\n", "m.csv");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_THAT(t->header, ElementsAre("a,b", "say \"hi\"", "two\nlines"));
  ASSERT_EQ(t->rows.size(), 2u);
  EXPECT_THAT(t->rows[0], ElementsAre(1.5, 2, 3));
  EXPECT_THAT(t->lines, ElementsAre(3, 5));
}

TEST(CsvTest, HeaderOnlyIsAnEmptyTable) {
  absl::StatusOr<CsvTable> t = ParseCsv("x,y\n", "m.csv");
  ASSERT_TRUE(t.ok());
  EXPECT_TRUE(t->rows.empty());
}

struct BadCase {
  const char* text;
  const char* message;
};

class CsvErrorTest : public ::testing::TestWithParam<BadCase> {};

TEST_P(CsvErrorTest, NamesFileLineAndColumn) {
  absl::StatusOr<CsvTable> t = ParseCsv(GetParam().text, "m.csv");
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(t.status().message(), GetParam().message);
}

INSTANTIATE_TEST_SUITE_P(
    Errors, CsvErrorTest,
    ::testing::Values(
        BadCase{"", "m.csv: no header row (the file is empty)"},
        BadCase{"\n\n", "m.csv: no header row (the file is empty)"},
        BadCase{"a,b\n1,2\n1,2,3\n", "m.csv: line 3 has 3 cells, the header has 2"},
        BadCase{"a,b\n1,2\n\n4\n", "m.csv: line 4 has 1 cells, the header has 2"},
        BadCase{"a,b\n1,2\n3,abc\n", "m.csv: line 3, column 2 (b): 'abc' is not a finite number"},
        BadCase{"a,b\n1,\n", "m.csv: line 2, column 2 (b): empty cell is not a finite number"},
        BadCase{"a,b\nnan,1\n", "m.csv: line 2, column 1 (a): 'nan' is not a finite number"},
        BadCase{"a,b\n1,inf\n", "m.csv: line 2, column 2 (b): 'inf' is not a finite number"},
        BadCase{"a,b\n1 2,3\n", "m.csv: line 2, column 1 (a): '1 2' is not a finite number"},
        BadCase{"a,,c\n", "m.csv: line 1, column 2: empty column name in the header row"},
        BadCase{"a,b,a\n",
                "m.csv: line 1, column 3: column name 'a' appears twice in the header row"},
        BadCase{"a,\"b\n\nc\",d\n1,x,2\n",
                "m.csv: line 4, column 2 (b\n\nc): 'x' is not a finite number"},
        BadCase{"a,b\n1,2\"\n",
                "m.csv: line 2: malformed quoting: a cell holding a quote must "
                "be quoted whole, its quotes doubled"},
        BadCase{"a,\"b\"c\n",
                "m.csv: line 1: malformed quoting: a cell holding a quote must be "
                "quoted whole, its quotes doubled"},
        BadCase{"a,b\n1,\"2\n3\n", "m.csv: line 2: a quoted cell is not closed"}));

TEST(CsvTest, MissingFileIsNotFoundAndNamesThePath) {
  const std::string path = ::testing::TempDir() + "/does_not_exist.csv";
  absl::StatusOr<CsvTable> t = ReadCsv(path);
  EXPECT_EQ(t.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(t.status().message(), path + ": cannot open: No such file or directory");
}

TEST(CsvTest, WriterOutputReadsBack) {
  const std::string path =
      ::testing::TempDir() + "/csv_writer_test_" + std::to_string(getpid()) + ".csv";
  absl::StatusOr<CsvWriter> w = CsvWriter::Open(path, {"x", "y"});
  ASSERT_TRUE(w.ok()) << w.status();
  w->Row({0.1, -2.5e-7});
  w->Row({1.0 / 3.0, 12345678.0});
  ASSERT_TRUE(w->Close().ok());
  absl::StatusOr<CsvTable> t = ReadCsv(path);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_THAT(t->header, ElementsAre("x", "y"));
  ASSERT_EQ(t->rows.size(), 2u);
  EXPECT_DOUBLE_EQ(t->rows[0][1], -2.5e-7);
  EXPECT_NEAR(t->rows[1][0], 1.0 / 3.0, 1e-10);
  EXPECT_EQ(t->rows[1][1], 12345678.0);
  std::remove(path.c_str());
}

// A header cell holding a NUL byte (the reader takes any bytes) is written whole: the line does
// not end at the NUL.
TEST(CsvTest, WriterWritesCellsWithNulBytesWhole) {
  const std::string path =
      ::testing::TempDir() + "/csv_writer_nul_test_" + std::to_string(getpid()) + ".csv";
  const std::string nul_name("a\0b", 3);
  absl::StatusOr<CsvWriter> w = CsvWriter::Open(path, {nul_name, "y"});
  ASSERT_TRUE(w.ok()) << w.status();
  w->Row({1.0, 2.0});
  ASSERT_TRUE(w->Close().ok());
  absl::StatusOr<CsvTable> t = ReadCsv(path);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_THAT(t->header, ElementsAre(nul_name, "y"));
  ASSERT_EQ(t->rows.size(), 1u);
  EXPECT_THAT(t->rows[0], ElementsAre(1.0, 2.0));
  std::remove(path.c_str());
}

// A header cell that the reader would not read back as it is gets quoted, and reads back whole.
TEST(CsvTest, WriterQuotesCellsThatNeedIt) {
  EXPECT_EQ(CsvWriter::QuoteIfNeeded("x"), "x");
  EXPECT_EQ(CsvWriter::QuoteIfNeeded(""), "");
  EXPECT_EQ(CsvWriter::QuoteIfNeeded("a,b"), "\"a,b\"");
  EXPECT_EQ(CsvWriter::QuoteIfNeeded("say \"hi\""), "\"say \"\"hi\"\"\"");
  EXPECT_EQ(CsvWriter::QuoteIfNeeded(" x"), "\" x\"");
  const std::string path =
      ::testing::TempDir() + "/csv_writer_quote_test_" + std::to_string(getpid()) + ".csv";
  const std::vector<std::string> header = {"a,b", "say \"hi\"", "two\nlines", " y ", "r\r"};
  absl::StatusOr<CsvWriter> w = CsvWriter::Open(path, header);
  ASSERT_TRUE(w.ok()) << w.status();
  w->Row({1.0, 2.0, 3.0, 4.0, 5.0});
  ASSERT_TRUE(w->Close().ok());
  absl::StatusOr<CsvTable> t = ReadCsv(path);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->header, header);
  ASSERT_EQ(t->rows.size(), 1u);
  EXPECT_THAT(t->rows[0], ElementsAre(1.0, 2.0, 3.0, 4.0, 5.0));
  std::remove(path.c_str());
}

TEST(CsvTest, FormatsNonFiniteCells) {
  EXPECT_EQ(CsvWriter::FormatCell(std::nan("")), "nan");
  EXPECT_EQ(CsvWriter::FormatCell(-HUGE_VAL), "-inf");
  EXPECT_EQ(CsvWriter::FormatCell(2.5), "2.5");
}

TEST(CsvTest, UnwritablePathNamesIt) {
  absl::StatusOr<CsvWriter> w = CsvWriter::Open("/nonexistent-dir/x.csv", {"x"});
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().message(),
            "/nonexistent-dir/x.csv: cannot write: No such file or directory");
}

}  // namespace
}  // namespace dynamem
