#include "client/cli/predict_command.h"

#include <cstdio>
#include <iostream>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/cli/csv.h"
#include "client/cli/flag_parser.h"
#include "client/cli/model_flags.h"
#include "core/memory/memory.h"
#include "core/model/llr_model.h"

namespace dynamem {
namespace {

constexpr char kDescription[] =
    "Predicts outputs for the rows of QUERIES from the samples in MEMORY by local linear\n"
    "regression (thesis Section 3-3). MEMORY has a header row; its first N columns are inputs,\n"
    "the rest outputs. QUERIES has a header row naming the same N input columns, in order.\n"
    "Prints CSV: per output column NAME, pred_NAME and pi_NAME (the half-width I of the\n"
    "prediction interval), then k (neighbours in the final fit) and accepted (1 or 0).\n"
    "A query the model cannot answer (e.g. a degenerate neighbourhood) prints empty pred_/pi_\n"
    "cells, k = 0 and accepted = 0, and its reason on stderr. Any error prints one line on\n"
    "stderr and exits with status 2.";

absl::Status CheckQueryHeader(const CsvTable& queries, const CsvTable& memory, int n) {
  if (static_cast<int>(queries.header.size()) != n) {
    return absl::InvalidArgumentError(absl::StrCat(queries.path, ": line 1 has ",
                                                   queries.header.size(), " columns, expected ", n,
                                                   " (the input columns of ", memory.path, ")"));
  }
  for (int c = 0; c < n; ++c) {
    if (queries.header[c] != memory.header[c]) {
      return absl::InvalidArgumentError(absl::StrCat(
          queries.path, ": line 1, column ", c + 1, " is '", queries.header[c], "', expected '",
          memory.header[c], "' (the query header must name the input columns of ", memory.path,
          ", in order)"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RunPredict(const std::string& path, absl::Span<const std::string> args) {
  std::string memory_path, queries_path;
  int n_inputs = 0;
  bool outliers = false;
  ModelFlags model;
  FlagParser parser(path, "--memory M.csv --queries Q.csv --inputs N [flags]", kDescription);
  parser.AddString("memory", &memory_path, "memory CSV: header row, N input then output columns",
                   /*required=*/true);
  parser.AddString("queries", &queries_path, "query CSV: header row, the N input columns",
                   /*required=*/true);
  parser.AddInt("inputs", &n_inputs, "number N of input columns in the memory CSV",
                NumericRange::AtLeast(1), /*required=*/true);
  model.Register(&parser);
  parser.AddBool("outliers", &outliers,
                 "reject outliers among the neighbours by PRESS (thesis Section 3-3-2)");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();

  absl::StatusOr<CsvTable> memory_csv = ReadCsv(memory_path);
  if (!memory_csv.ok()) return memory_csv.status();
  const int columns = static_cast<int>(memory_csv->header.size());
  if (n_inputs > columns - 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("--inputs must be in [1, ", columns - 1, "] for ", memory_path, " (", columns,
                     " columns, at least one of them an output), got ", n_inputs));
  }
  const int rows = static_cast<int>(memory_csv->rows.size());
  if (model.k > rows) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--k ", model.k, " is larger than the memory: ", memory_path, " has ", rows, " data rows"));
  }
  absl::StatusOr<CsvTable> queries = ReadCsv(queries_path);
  if (!queries.ok()) return queries.status();
  if (absl::Status s = CheckQueryHeader(*queries, *memory_csv, n_inputs); !s.ok()) return s;

  std::vector<int> inputs, outputs;
  for (int c = 0; c < columns; ++c) (c < n_inputs ? inputs : outputs).push_back(c);
  absl::StatusOr<ModelSetup> setup = MakeModelSetup(model, *memory_csv, inputs, outputs);
  if (!setup.ok()) return setup.status();
  setup->llr.reject_outliers = outliers;

  absl::StatusOr<std::unique_ptr<Memory>> memory = Memory::Create(setup->memory);
  if (!memory.ok()) return memory.status();
  for (int r = 0; r < rows; ++r) {
    const std::vector<double>& row = memory_csv->rows[r];
    absl::Span<const double> values(row);
    if (absl::StatusOr<SampleId> id =
            (*memory)->Add(values.subspan(0, n_inputs), values.subspan(n_inputs));
        !id.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(memory_path, ": line ", memory_csv->lines[r], ": ", id.status().message()));
    }
  }
  absl::StatusOr<LlrModel> llr = LlrModel::Create(**memory, setup->llr);
  if (!llr.ok()) return llr.status();

  std::vector<std::string> header;
  for (int c = n_inputs; c < columns; ++c) {
    header.push_back(absl::StrCat("pred_", memory_csv->header[c]));
    header.push_back(absl::StrCat("pi_", memory_csv->header[c]));
  }
  header.push_back("k");
  header.push_back("accepted");
  CsvWriter out = CsvWriter::ForStream(stdout, header);
  const int n_outputs = columns - n_inputs;
  Prediction prediction;
  std::vector<std::string> cells;
  for (size_t q = 0; q < queries->rows.size(); ++q) {
    if (absl::Status s = llr->Predict(queries->rows[q], &prediction); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(queries_path, ": line ", queries->lines[q], ": ", s.message()));
    }
    cells.clear();
    const bool answered = prediction.verdict != Verdict::kNoAnswer;
    for (int j = 0; j < n_outputs; ++j) {
      cells.push_back(answered ? CsvWriter::FormatCell(prediction.mean[j]) : "");
      cells.push_back(answered ? CsvWriter::FormatCell(prediction.interval[j]) : "");
    }
    cells.push_back(absl::StrCat(answered ? prediction.k : 0));
    cells.push_back(prediction.accepted() ? "1" : "0");
    out.TextRow(cells);
    if (!answered) {
      std::cerr << queries_path << ": line " << queries->lines[q]
                << ": no answer: " << prediction.reason << "\n";
    }
  }
  return out.Close();
}

}  // namespace dynamem
