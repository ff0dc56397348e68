#include "client/cli/model_flags.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace dynamem {
namespace {

int Position(const std::vector<int>& columns, int column) {
  const auto it = std::find(columns.begin(), columns.end(), column);
  return it == columns.end() ? -1 : static_cast<int>(it - columns.begin());
}

absl::StatusOr<double> ParsePeriod(absl::string_view text, absl::string_view entry) {
  double factor = 1.0;
  absl::string_view number = text;
  if (absl::ConsumeSuffix(&number, "pi")) {
    factor = M_PI;
    if (number.empty()) number = "1";
  }
  double period;
  if (!absl::SimpleAtod(number, &period) || !std::isfinite(period) || period <= 0.0) {
    return absl::InvalidArgumentError(absl::StrCat("--periodic: period '", text, "' in '", entry,
                                                   "' must be a number > 0 (or like 2pi)"));
  }
  return period * factor;
}

}  // namespace

void ModelFlags::Register(FlagParser* parser) {
  parser->AddInt("k", &k, "number of nearest neighbours", NumericRange::AtLeast(1));
  parser->AddString("norm", &norm, "distance measure over inputs: l1, l2 or linf");
  parser->AddDouble("confidence", &confidence, "confidence level of the prediction intervals",
                    NumericRange::Open(0.0, 1.0));
  parser->AddString("periodic", &periodic,
                    "periodic columns COL:PERIOD[:REF],... ; COL is a header name, or a 0-based "
                    "column index; PERIOD like 6.2832 or 2pi; REF an input column that an "
                    "angular output is predicted relative to");
}

absl::StatusOr<int> ResolveColumn(const CsvTable& table, const std::string& text,
                                  const std::string& flag) {
  if (const int named = table.ColumnIndex(text); named >= 0) return named;
  int index;
  if (absl::SimpleAtoi(text, &index)) {
    if (index >= 0 && index < static_cast<int>(table.header.size())) return index;
    return absl::InvalidArgumentError(absl::StrCat(flag, ": column index ", index,
                                                   " is out of range: ", table.path, " has ",
                                                   table.header.size(), " columns (0-based)"));
  }
  return absl::InvalidArgumentError(
      absl::StrCat(flag, ": '", text, "' is not a column of ", table.path,
                   " (columns: ", absl::StrJoin(table.header, ", "), ")"));
}

absl::StatusOr<ModelSetup> MakeModelSetup(const ModelFlags& flags, const CsvTable& table,
                                          const std::vector<int>& inputs,
                                          const std::vector<int>& outputs) {
  ModelSetup setup;
  setup.memory.input_dim = static_cast<int>(inputs.size());
  setup.memory.output_dim = static_cast<int>(outputs.size());
  if (!ParseNorm(flags.norm.c_str(), &setup.memory.metric.norm)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--norm: '", flags.norm, "' is not l1, l2 or linf"));
  }
  // The fit has a slope per input and a bias; the interval needs one more degree of freedom.
  const int min_k = static_cast<int>(inputs.size()) + 2;
  if (flags.k < min_k) {
    return absl::InvalidArgumentError(
        absl::StrCat("--k ", flags.k, " is too small for ", inputs.size(),
                     " inputs: local linear regression needs K >= inputs + 2 = ", min_k));
  }
  setup.llr.k = flags.k;
  setup.llr.confidence = flags.confidence;
  setup.output_periods.assign(outputs.size(), 0.0);
  std::vector<double> input_periods(inputs.size(), 0.0);
  std::vector<int> seen;
  for (absl::string_view entry : absl::StrSplit(flags.periodic, ',', absl::SkipWhitespace())) {
    entry = absl::StripAsciiWhitespace(entry);
    const std::vector<std::string> parts = absl::StrSplit(entry, ':');
    if (parts.size() != 2 && parts.size() != 3) {
      return absl::InvalidArgumentError(
          absl::StrCat("--periodic: entry '", entry, "' must be COL:PERIOD or COL:PERIOD:REF"));
    }
    absl::StatusOr<int> column = ResolveColumn(table, parts[0], "--periodic");
    if (!column.ok()) return column.status();
    absl::StatusOr<double> period = ParsePeriod(parts[1], entry);
    if (!period.ok()) return period.status();
    const std::string& name = table.header[*column];
    if (std::find(seen.begin(), seen.end(), *column) != seen.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--periodic: column '", name, "' is given twice"));
    }
    seen.push_back(*column);
    if (const int in = Position(inputs, *column); in >= 0) {
      if (parts.size() == 3) {
        return absl::InvalidArgumentError(absl::StrCat(
            "--periodic: '", entry, "': REF is only for output columns, '", name, "' is an input"));
      }
      input_periods[in] = *period;
    } else if (const int out = Position(outputs, *column); out >= 0) {
      PeriodicOutput periodic{out, *period, -1};
      if (parts.size() == 3) {
        absl::StatusOr<int> ref = ResolveColumn(table, parts[2], "--periodic");
        if (!ref.ok()) return ref.status();
        periodic.reference_input = Position(inputs, *ref);
        if (periodic.reference_input < 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              "--periodic: reference '", parts[2], "' in '", entry, "' is not an input column"));
        }
      }
      setup.output_periods[out] = *period;
      setup.llr.periodic_outputs.push_back(periodic);
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "--periodic: column '", name, "' is neither an input nor an output of the model"));
    }
  }
  if (std::any_of(input_periods.begin(), input_periods.end(), [](double p) { return p > 0; })) {
    setup.memory.metric.periods = input_periods;
  }
  if (absl::Status s = setup.memory.Validate(); !s.ok()) return s;
  if (absl::Status s = setup.llr.Validate(setup.memory.input_dim, setup.memory.output_dim);
      !s.ok()) {
    return s;
  }
  return setup;
}

}  // namespace dynamem
