// The CSV reader (client/cli/csv.h) on arbitrary text: it must answer a table or an error
// naming the file, never crash; a table must keep its promises (a non-empty header of distinct,
// non-empty names, every row as wide as the header and finite, line numbers increasing), and
// writing it with CsvWriter at 17 digits must read back as the same table.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/string_view.h"
#include "client/cli/csv.h"
#include "tests/fuzz/fuzz_input.h"

namespace dynamem::fuzz {
namespace {

void CheckTable(const CsvTable& table) {
  if (table.header.empty()) Fail("a table without a header");
  std::set<std::string> names;
  for (const std::string& name : table.header) {
    if (name.empty() || !names.insert(name).second) Fail("an empty or repeated column name");
  }
  if (table.rows.size() != table.lines.size()) Fail("rows and line numbers differ in count");
  int previous_line = 1;
  for (size_t r = 0; r < table.rows.size(); ++r) {
    if (table.rows[r].size() != table.header.size())
      Fail("a row narrower or wider than the header");
    if (table.lines[r] <= previous_line) Fail("line numbers do not increase past the header");
    previous_line = table.lines[r];
    for (double v : table.rows[r]) {
      if (!std::isfinite(v)) Fail("a cell that is not finite");
    }
  }
}

// The table as CsvWriter writes it at 17 significant digits (an exact round trip), read back
// by ReadCsv.
absl::StatusOr<CsvTable> WrittenAndRead(const CsvTable& table) {
  static const std::string path = "/tmp/csv_fuzz_" + std::to_string(getpid()) + ".csv";
  absl::StatusOr<CsvWriter> writer = CsvWriter::Open(path, table.header, 17);
  if (!writer.ok()) Fail("cannot write the temporary file");
  for (const std::vector<double>& row : table.rows) writer->Row(row);
  if (!writer->Close().ok()) Fail("writing the temporary file failed");
  absl::StatusOr<CsvTable> again = ReadCsv(path);
  std::remove(path.c_str());
  return again;
}

}  // namespace
}  // namespace dynamem::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace dynamem;
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<CsvTable> table = ParseCsv(text, "fuzz.csv");
  if (!table.ok()) {
    if (!absl::StartsWith(table.status().message(), "fuzz.csv: ")) {
      fuzz::Fail("an error that does not name the file");
    }
    return 0;
  }
  fuzz::CheckTable(*table);
  absl::StatusOr<CsvTable> again = fuzz::WrittenAndRead(*table);
  if (!again.ok()) {
    std::fprintf(stderr, "%s\n", std::string(again.status().message()).c_str());
    fuzz::Fail("a written table does not read back");
  }
  if (again->header != table->header || again->rows != table->rows) {
    fuzz::Fail("a written table reads back as another table");
  }
  return 0;
}
