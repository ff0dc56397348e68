#include "client/cli/csv.h"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace dynamem {
namespace {

std::vector<absl::string_view> SplitCells(absl::string_view line) {
  std::vector<absl::string_view> cells = absl::StrSplit(line, ',');
  for (absl::string_view& cell : cells) cell = absl::StripAsciiWhitespace(cell);
  return cells;
}

}  // namespace

int CsvTable::ColumnIndex(absl::string_view name) const {
  for (size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

absl::StatusOr<CsvTable> ParseCsv(absl::string_view text, const std::string& path) {
  CsvTable table;
  table.path = path;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty()) continue;
    std::vector<absl::string_view> cells = SplitCells(line);
    if (table.header.empty()) {
      for (size_t c = 0; c < cells.size(); ++c) {
        if (cells[c].empty()) {
          return absl::InvalidArgumentError(absl::StrCat(path, ": line ", line_number, ", column ",
                                                         c + 1,
                                                         ": empty column name in the header row"));
        }
        if (table.ColumnIndex(cells[c]) >= 0) {
          return absl::InvalidArgumentError(absl::StrCat(path, ": line ", line_number, ", column ",
                                                         c + 1, ": column name '", cells[c],
                                                         "' appears twice in the header row"));
        }
        table.header.emplace_back(cells[c]);
      }
      continue;
    }
    if (cells.size() != table.header.size()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": line ", line_number, " has ",
                                                     cells.size(), " cells, the header has ",
                                                     table.header.size()));
    }
    std::vector<double> row(cells.size());
    for (size_t c = 0; c < cells.size(); ++c) {
      if (!absl::SimpleAtod(cells[c], &row[c]) || !std::isfinite(row[c])) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": line ", line_number, ", column ", c + 1, " (", table.header[c],
                         "): ", cells[c].empty() ? "empty cell" : absl::StrCat("'", cells[c], "'"),
                         " is not a finite number"));
      }
    }
    table.rows.push_back(std::move(row));
    table.lines.push_back(line_number);
  }
  if (table.header.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": no header row (the file is empty)"));
  }
  return table;
}

absl::StatusOr<CsvTable> ReadCsv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat(path, ": read error"));
  return ParseCsv(text.str(), path);
}

void CsvWriter::FileCloser::operator()(std::FILE* f) const {
  if (owned) std::fclose(f);
}

CsvWriter::CsvWriter(std::string path, std::FILE* stream, bool owned, int digits)
    : path_(std::move(path)), digits_(digits), stream_(stream, FileCloser{owned}) {}

absl::StatusOr<CsvWriter> CsvWriter::Open(const std::string& path,
                                          const std::vector<std::string>& header, int digits) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    return absl::PermissionDeniedError(
        absl::StrCat(path, ": cannot write: ", std::strerror(errno)));
  }
  CsvWriter writer(path, f, true, digits);
  writer.TextRow(header);
  return writer;
}

CsvWriter CsvWriter::ForStream(std::FILE* stream, const std::vector<std::string>& header) {
  CsvWriter writer("<stdout>", stream, false, 10);
  writer.TextRow(header);
  return writer;
}

std::string CsvWriter::FormatCell(double value, int digits) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  return absl::StrFormat("%.*g", digits, value);
}

void CsvWriter::Row(absl::Span<const double> values) {
  std::string line;
  for (size_t i = 0; i < values.size(); ++i) {
    if (i > 0) line += ',';
    line += FormatCell(values[i], digits_);
  }
  line += '\n';
  Write(line);
}

void CsvWriter::TextRow(absl::Span<const std::string> cells) {
  Write(absl::StrCat(absl::StrJoin(cells, ","), "\n"));
}

void CsvWriter::Write(absl::string_view line) {
  // fwrite, not fputs: a cell holding a NUL byte would end the line there, newline and all.
  std::fwrite(line.data(), 1, line.size(), stream_.get());
}

absl::Status CsvWriter::Close() {
  std::FILE* f = stream_.get();
  const bool owned = stream_.get_deleter().owned;
  bool failed = std::fflush(f) != 0 || std::ferror(f) != 0;
  stream_.release();
  if (owned && std::fclose(f) != 0) failed = true;
  if (failed) return absl::DataLossError(absl::StrCat(path_, ": write error"));
  return absl::OkStatus();
}

}  // namespace dynamem
