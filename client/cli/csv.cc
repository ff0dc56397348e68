#include "client/cli/csv.h"

#include <csv.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"

namespace dynamem {
namespace {

// What the reader ignores around an unquoted cell: ASCII white space but the line feed, which
// alone ends a row (a lone CR stays inside its cell, as a quoted one does anywhere).
int IsSpace(unsigned char c) { return c != '\n' && absl::ascii_isspace(c); }
int IsRowEnd(unsigned char c) { return c == '\n'; }

// Adds one row of `cells` read on file line `line`: the header first, then the numeric rows.
absl::Status AddRow(const std::vector<std::string>& cells, int line, CsvTable* table) {
  const std::string& path = table->path;
  if (table->header.empty()) {
    for (size_t c = 0; c < cells.size(); ++c) {
      if (cells[c].empty()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": line ", line, ", column ", c + 1,
                                                       ": empty column name in the header row"));
      }
      if (table->ColumnIndex(cells[c]) >= 0) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": line ", line, ", column ", c + 1,
                                                       ": column name '", cells[c],
                                                       "' appears twice in the header row"));
      }
      table->header.push_back(cells[c]);
    }
    return absl::OkStatus();
  }
  if (cells.size() != table->header.size()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": line ", line, " has ", cells.size(),
                                                   " cells, the header has ",
                                                   table->header.size()));
  }
  std::vector<double> row(cells.size());
  for (size_t c = 0; c < cells.size(); ++c) {
    if (!absl::SimpleAtod(cells[c], &row[c]) || !std::isfinite(row[c])) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": line ", line, ", column ", c + 1, " (", table->header[c],
                       "): ", cells[c].empty() ? "empty cell" : absl::StrCat("'", cells[c], "'"),
                       " is not a finite number"));
    }
  }
  table->rows.push_back(std::move(row));
  table->lines.push_back(line);
  return absl::OkStatus();
}

// libcsv's callbacks collect a row's cells; the first error stops the parse.
struct ParseState {
  CsvTable table;
  std::vector<std::string> cells;
  int line = 0;      // the file line being parsed
  int row_line = 0;  // the line the current row began on; 0 between rows
  absl::Status status;
};

void OnCell(void* data, size_t size, void* state) {
  ParseState& s = *static_cast<ParseState*>(state);
  s.cells.emplace_back(size == 0 ? "" : std::string(static_cast<const char*>(data), size));
}

void OnRowEnd(int /*terminator*/, void* state) {
  ParseState& s = *static_cast<ParseState*>(state);
  if (s.status.ok()) s.status = AddRow(s.cells, s.row_line != 0 ? s.row_line : s.line, &s.table);
  s.cells.clear();
  s.row_line = 0;
}

struct ParserDeleter {
  void operator()(csv_parser* p) const {
    csv_free(p);
    delete p;
  }
};

}  // namespace

int CsvTable::ColumnIndex(absl::string_view name) const {
  for (size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

absl::StatusOr<CsvTable> ParseCsv(absl::string_view text, const std::string& path) {
  std::unique_ptr<csv_parser, ParserDeleter> parser(new csv_parser);
  if (csv_init(parser.get(), CSV_STRICT | CSV_STRICT_FINI) != 0) {
    return absl::ResourceExhaustedError(absl::StrCat(path, ": cannot start the CSV parser"));
  }
  csv_set_space_func(parser.get(), IsSpace);
  csv_set_term_func(parser.get(), IsRowEnd);
  ParseState state;
  state.table.path = path;
  // Line by line, so that each row knows the line it began on.
  for (size_t begin = 0; begin < text.size() && state.status.ok();) {
    const size_t end = std::min(text.find('\n', begin), text.size() - 1) + 1;
    const absl::string_view line = text.substr(begin, end - begin);
    begin = end;
    ++state.line;
    if (state.row_line == 0 && !absl::StripAsciiWhitespace(line).empty()) {
      state.row_line = state.line;
    }
    if (csv_parse(parser.get(), line.data(), line.size(), OnCell, OnRowEnd, &state) !=
        line.size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": line ", state.line, ": ",
          csv_error(parser.get()) == CSV_EPARSE
              ? "malformed quoting: a cell holding a quote must be quoted whole, its quotes doubled"
              : csv_strerror(csv_error(parser.get()))));
    }
  }
  if (state.status.ok() && csv_fini(parser.get(), OnCell, OnRowEnd, &state) != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": line ", state.row_line, ": a quoted cell is not closed"));
  }
  if (!state.status.ok()) return state.status;
  if (state.table.header.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": no header row (the file is empty)"));
  }
  return std::move(state.table);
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

std::string CsvWriter::QuoteIfNeeded(absl::string_view cell) {
  const bool needs_quotes =
      cell.find_first_of(",\"\n\r") != absl::string_view::npos ||
      (!cell.empty() && (absl::ascii_isspace(cell.front()) || absl::ascii_isspace(cell.back())));
  if (!needs_quotes) return std::string(cell);
  std::string quoted(csv_write(nullptr, 0, cell.data(), cell.size()), '\0');
  csv_write(quoted.data(), quoted.size(), cell.data(), cell.size());
  return quoted;
}

void CsvWriter::TextRow(absl::Span<const std::string> cells) {
  std::string line;
  for (size_t i = 0; i < cells.size(); ++i) {
    if (i > 0) line += ',';
    line += QuoteIfNeeded(cells[i]);
  }
  line += '\n';
  Write(line);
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
