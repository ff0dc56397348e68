// `dynamem lab model-study`: the memory-size study of thesis Section 3-4-2 on a user's own logged
// transitions (the thesis' humanoid data are not public; this is how LLR is checked on a robot).
#include <algorithm>
#include <iostream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "client/cli/csv.h"
#include "client/cli/flag_parser.h"
#include "client/cli/model_flags.h"
#include "client/lab/lab_commands.h"
#include "client/lab/lab_output.h"
#include "client/lab/memory_study.h"

namespace dynamem {
namespace {

constexpr char kDescription[] =
    "Streams the rows of FILE.csv in order: each row's outputs are predicted from the memory of\n"
    "the rows before it (nearest neighbour, K-NN average and LLR), then the row is added.\n"
    "Writes stream.csv (per row: memory size, each output, the three predictions and the LLR\n"
    "interval) and rms_vs_memory.csv (RMS error and RMS LLR interval per window of rows, against\n"
    "memory size), and plots them. Columns are header names (or 0-based indices); other columns\n"
    "of the file are ignored.";

absl::StatusOr<std::vector<int>> ResolveColumns(const CsvTable& table, const std::string& list,
                                                const std::string& flag) {
  std::vector<int> columns;
  for (absl::string_view name : absl::StrSplit(list, ',', absl::SkipWhitespace())) {
    absl::StatusOr<int> column =
        ResolveColumn(table, std::string(absl::StripAsciiWhitespace(name)), flag);
    if (!column.ok()) return column.status();
    if (std::find(columns.begin(), columns.end(), *column) != columns.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(flag, ": column '", table.header[*column], "' is listed twice"));
    }
    columns.push_back(*column);
  }
  if (columns.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(flag, ": needs at least one column"));
  }
  return columns;
}

std::vector<std::vector<double>> Select(const CsvTable& table, const std::vector<int>& columns) {
  std::vector<std::vector<double>> out;
  for (const std::vector<double>& row : table.rows) {
    std::vector<double>& selected = out.emplace_back();
    for (int c : columns) selected.push_back(row[c]);
  }
  return out;
}

}  // namespace

absl::Status RunLabModelStudy(const std::string& path, absl::Span<const std::string> args) {
  std::string data_path, input_list, output_list, out_dir = "lab-out/model-study";
  int window = 100;
  bool no_plots = false;
  ModelFlags model;
  model.k = 10;
  FlagParser parser(path,
                    "--data FILE.csv --inputs a,b,c --outputs d,e [--k K] [--norm l1|l2|linf] "
                    "[--periodic COL:PERIOD,...] [--out DIR]",
                    kDescription);
  parser.AddString("data", &data_path, "CSV of logged transitions with a header row",
                   /*required=*/true);
  parser.AddString("inputs", &input_list, "comma-separated input columns (state, action)",
                   /*required=*/true);
  parser.AddString("outputs", &output_list, "comma-separated output columns (next state)",
                   /*required=*/true);
  model.Register(&parser);
  parser.AddInt("window", &window, "rows per RMS point", NumericRange::AtLeast(1));
  parser.AddString("out", &out_dir, "folder for the CSV and PNG files");
  parser.AddBool("no-plots", &no_plots, "write the CSV files only");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();

  absl::StatusOr<CsvTable> table = ReadCsv(data_path);
  if (!table.ok()) return table.status();
  absl::StatusOr<std::vector<int>> inputs = ResolveColumns(*table, input_list, "--inputs");
  if (!inputs.ok()) return inputs.status();
  absl::StatusOr<std::vector<int>> outputs = ResolveColumns(*table, output_list, "--outputs");
  if (!outputs.ok()) return outputs.status();
  for (int c : *outputs) {
    if (std::find(inputs->begin(), inputs->end(), c) != inputs->end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--outputs: column '", table->header[c], "' is also listed in --inputs"));
    }
  }
  if (table->rows.size() < static_cast<size_t>(window)) {
    return absl::InvalidArgumentError(absl::StrCat(data_path, " has ", table->rows.size(),
                                                   " data rows, fewer than --window ", window));
  }
  absl::StatusOr<ModelSetup> setup = MakeModelSetup(model, *table, *inputs, *outputs);
  if (!setup.ok()) return setup.status();
  absl::StatusOr<LabOutput> out = LabOutput::Create(out_dir);
  if (!out.ok()) return out.status();

  MemoryStudyOptions options;
  options.memory = setup->memory;
  options.llr = setup->llr;
  options.output_periods = setup->output_periods;
  const std::vector<std::vector<double>> x = Select(*table, *inputs);
  const std::vector<std::vector<double>> y = Select(*table, *outputs);
  absl::StatusOr<std::vector<RowPrediction>> rows = RunMemoryStudy(x, y, options);
  if (!rows.ok())
    return absl::Status(rows.status().code(),
                        absl::StrCat(data_path, ": ", rows.status().message()));
  std::vector<std::string> names;
  for (int c : *outputs) names.push_back(table->header[c]);
  if (absl::Status s = WriteMemoryStudy(*out, "", names, *rows, y, {}, options.output_periods, 0,
                                        rows->size(), window);
      !s.ok()) {
    return s;
  }
  PrintMemoryStudySummary(RmsByWindow(*rows, y, options.output_periods, 0, rows->size(), window),
                          {}, std::cout);
  return no_plots ? absl::OkStatus() : out->Plot("model-study");
}

}  // namespace dynamem
