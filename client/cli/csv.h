// Numeric CSV files with a header row: the memory, query and transition files of the `dynamem`
// CLI and the tables the lab experiments write. RFC 4180 (libcsv, strict): commas separate cells,
// a quoted cell may hold commas, doubled quotes and line breaks; spaces around an unquoted cell,
// CR line ends and blank lines are ignored; every data cell is a finite number. Error messages
// name the file, the line (1-based, the header is line 1; a row's first line) and the column
// (1-based, with its header name). Plain values and free functions; thread-compatible.
#ifndef DYNAMEM_CLIENT_CLI_CSV_H_
#define DYNAMEM_CLIENT_CLI_CSV_H_

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace dynamem {

struct CsvTable {
  std::string path;
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;  // every row has header.size() cells
  std::vector<int> lines;                 // the file line of each row, for messages

  // The index of the column called `name`, or -1.
  int ColumnIndex(absl::string_view name) const;
};

// Reads `path`. INVALID_ARGUMENT (NOT_FOUND when it cannot be opened) with one line, e.g.
//   "mem.csv: line 4, column 2 (x2): 'abc' is not a number"
//   "mem.csv: line 7 has 3 cells, the header has 4"
//   "mem.csv: no header row (the file is empty)"
//   "mem.csv: line 5: a quoted cell is not closed"
absl::StatusOr<CsvTable> ReadCsv(const std::string& path);

// Parses CSV text as if read from a file called `path` (ReadCsv's parser, for tests).
absl::StatusOr<CsvTable> ParseCsv(absl::string_view text, const std::string& path);

// Writes a CSV table row by row. Numbers use `digits` significant digits: 10 by default (plenty
// for plots), 17 for an exact round trip of doubles; non-finite values print as nan / inf.
class CsvWriter {
 public:
  // NOT_FOUND / PERMISSION_DENIED style errors name the path.
  static absl::StatusOr<CsvWriter> Open(const std::string& path,
                                        const std::vector<std::string>& header, int digits = 10);
  // A writer on an already open stream (stdout), not closed by the writer.
  static CsvWriter ForStream(std::FILE* stream, const std::vector<std::string>& header);

  void Row(absl::Span<const double> values);
  // A row of preformatted cells (e.g. empty cells for a missing answer); a cell the reader would
  // not read back as it is (a comma, quote or line break in it, spaces around it) is quoted.
  void TextRow(absl::Span<const std::string> cells);
  // Flushes and closes; reports a write error (disk full) naming the path.
  absl::Status Close();
  const std::string& path() const { return path_; }

  static std::string FormatCell(double value, int digits = 10);
  // `cell` as TextRow writes it.
  static std::string QuoteIfNeeded(absl::string_view cell);

 private:
  struct FileCloser {
    bool owned;
    void operator()(std::FILE* f) const;
  };
  CsvWriter(std::string path, std::FILE* stream, bool owned, int digits);
  void Write(absl::string_view line);

  std::string path_;
  int digits_;
  std::unique_ptr<std::FILE, FileCloser> stream_;
};

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_CSV_H_
