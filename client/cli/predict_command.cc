#include "client/cli/predict_command.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/cli/csv.h"
#include "client/cli/flag_parser.h"
#include "client/cli/model_flags.h"
#include "client/cli/server_flags.h"
#include "client/lib/client.h"
#include "core/memory/memory.h"
#include "core/model/llr_model.h"
#include "nlohmann/json.hpp"

namespace dynamem {
namespace {

constexpr char kDescription[] =
    "Local (--memory): predicts outputs for the rows of QUERIES from the samples in MEMORY by\n"
    "local linear regression (thesis Section 3-3). MEMORY has a header row; its first N columns\n"
    "are inputs, the rest outputs. QUERIES has a header row naming the same N input columns, in\n"
    "order. Prints CSV: per output column NAME, pred_NAME and pi_NAME (the half-width I of the\n"
    "prediction interval), then k (neighbours in the final fit) and accepted (1 or 0).\n"
    "Remote (--session): the forward model (s, a) -> (s', r) of a dynamemd session answers, for\n"
    "the rows of QUERIES (header: the session's state dimensions, then action) or for one\n"
    "--state and --action. Prints CSV: per state dimension NAME, pred_NAME and pi_NAME, then\n"
    "pred_reward, pi_reward, k and accepted; with --json one object {\"predictions\": [...]}.\n"
    "A query the model cannot answer (e.g. a degenerate neighbourhood) prints empty pred_/pi_\n"
    "cells, k = 0 and accepted = 0, and its reason on stderr. Any error prints one line on\n"
    "stderr and exits with status 2.";

// The flags of both modes.
struct PredictFlags {
  std::string memory_path, queries_path;
  int n_inputs = 0;  // 0: not given (its range is >= 1)
  bool outliers = false;
  ModelFlags model;
  std::string session, state;
  int action = -1;  // -1: not given (its range is >= 0)
  bool json = false;
  ServerFlags server;
};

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

absl::Status LocalPredict(const PredictFlags& flags) {
  absl::StatusOr<CsvTable> memory_csv = ReadCsv(flags.memory_path);
  if (!memory_csv.ok()) return memory_csv.status();
  const int columns = static_cast<int>(memory_csv->header.size());
  if (flags.n_inputs > columns - 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("--inputs must be in [1, ", columns - 1, "] for ", flags.memory_path, " (",
                     columns, " columns, at least one of them an output), got ", flags.n_inputs));
  }
  const int rows = static_cast<int>(memory_csv->rows.size());
  if (flags.model.k > rows) {
    return absl::InvalidArgumentError(
        absl::StrCat("--k ", flags.model.k, " is larger than the memory: ", flags.memory_path,
                     " has ", rows, " data rows"));
  }
  absl::StatusOr<CsvTable> queries = ReadCsv(flags.queries_path);
  if (!queries.ok()) return queries.status();
  if (absl::Status s = CheckQueryHeader(*queries, *memory_csv, flags.n_inputs); !s.ok()) return s;

  std::vector<int> inputs, outputs;
  for (int c = 0; c < columns; ++c) (c < flags.n_inputs ? inputs : outputs).push_back(c);
  absl::StatusOr<ModelSetup> setup = MakeModelSetup(flags.model, *memory_csv, inputs, outputs);
  if (!setup.ok()) return setup.status();
  setup->llr.reject_outliers = flags.outliers;

  absl::StatusOr<std::unique_ptr<Memory>> memory = Memory::Create(setup->memory);
  if (!memory.ok()) return memory.status();
  for (int r = 0; r < rows; ++r) {
    const std::vector<double>& row = memory_csv->rows[r];
    absl::Span<const double> values(row);
    if (absl::StatusOr<SampleId> id =
            (*memory)->Add(values.subspan(0, flags.n_inputs), values.subspan(flags.n_inputs));
        !id.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          flags.memory_path, ": line ", memory_csv->lines[r], ": ", id.status().message()));
    }
  }
  absl::StatusOr<LlrModel> llr = LlrModel::Create(**memory, setup->llr);
  if (!llr.ok()) return llr.status();

  std::vector<std::string> header;
  for (int c = flags.n_inputs; c < columns; ++c) {
    header.push_back(absl::StrCat("pred_", memory_csv->header[c]));
    header.push_back(absl::StrCat("pi_", memory_csv->header[c]));
  }
  header.push_back("k");
  header.push_back("accepted");
  CsvWriter out = CsvWriter::ForStream(stdout, header);
  const int n_outputs = columns - flags.n_inputs;
  Prediction prediction;
  std::vector<std::string> cells;
  for (size_t q = 0; q < queries->rows.size(); ++q) {
    if (absl::Status s = llr->Predict(queries->rows[q], &prediction); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(flags.queries_path, ": line ", queries->lines[q], ": ", s.message()));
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
      std::cerr << flags.queries_path << ": line " << queries->lines[q]
                << ": no answer: " << prediction.reason << "\n";
    }
  }
  return out.Close();
}

// The queries of a remote prediction: the rows of --queries or the one of --state and --action.
absl::StatusOr<std::vector<v1::PredictQuery>> RemoteQueries(const PredictFlags& flags,
                                                            const std::string& session,
                                                            const v1::SessionOptions& options) {
  const std::vector<std::string> names = StateNames(options);
  const int num_actions = options.actions_size();
  std::vector<v1::PredictQuery> queries;
  if (flags.queries_path.empty()) {
    absl::StatusOr<std::vector<double>> state = ParseNumberList("state", flags.state);
    if (!state.ok()) return state.status();
    if (state->size() != names.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--state has ", state->size(), " values, session ", session, " has ",
                       names.size(), " state dimensions (", absl::StrJoin(names, ", "), ")"));
    }
    if (flags.action >= num_actions) {
      return absl::InvalidArgumentError(absl::StrCat("--action must be in [0, ", num_actions,
                                                     ") for session ", session, ", got ",
                                                     flags.action));
    }
    v1::PredictQuery& query = queries.emplace_back();
    query.mutable_state()->Add(state->begin(), state->end());
    query.set_action(flags.action);
    return queries;
  }
  absl::StatusOr<CsvTable> csv = ReadCsv(flags.queries_path);
  if (!csv.ok()) return csv.status();
  std::vector<std::string> header = names;
  header.push_back("action");
  if (csv->header != header) {
    return absl::InvalidArgumentError(
        absl::StrCat(flags.queries_path, ": the header is '", absl::StrJoin(csv->header, ","),
                     "', expected '", absl::StrJoin(header, ","),
                     "' (the state dimensions of session ", session, ", then action)"));
  }
  const int dims = static_cast<int>(names.size());
  for (size_t r = 0; r < csv->rows.size(); ++r) {
    const std::vector<double>& row = csv->rows[r];
    const double action = row[dims];
    if (action != std::floor(action) || action < 0 || action >= num_actions) {
      return absl::InvalidArgumentError(absl::StrCat(
          flags.queries_path, ": line ", csv->lines[r], ", column ", dims + 1, " (action): ",
          CsvWriter::FormatCell(action), " is not an action index in [0, ", num_actions, ")"));
    }
    v1::PredictQuery& query = queries.emplace_back();
    query.mutable_state()->Add(row.begin(), row.begin() + dims);
    query.set_action(static_cast<int>(action));
  }
  return queries;
}

// The API's bound on the queries of one Predict call.
constexpr size_t kMaxQueriesPerCall = 10000;

absl::Status RemotePredict(const PredictFlags& flags) {
  absl::StatusOr<std::unique_ptr<Client>> client = flags.server.Connect();
  if (!client.ok()) return client.status();
  const v1::SessionRef ref = SessionName(flags.session);
  absl::StatusOr<v1::Session> session = (*client)->GetSession(ref);
  if (!session.ok()) return session.status();
  absl::StatusOr<std::vector<v1::PredictQuery>> queries =
      RemoteQueries(flags, flags.session, session->options());
  if (!queries.ok()) return queries.status();
  std::vector<v1::Prediction> predictions;
  for (size_t begin = 0; begin < queries->size(); begin += kMaxQueriesPerCall) {
    const size_t size = std::min(queries->size() - begin, kMaxQueriesPerCall);
    absl::StatusOr<std::vector<v1::Prediction>> part =
        (*client)->Predict(ref, absl::MakeConstSpan(*queries).subspan(begin, size));
    if (!part.ok()) return part.status();
    predictions.insert(predictions.end(), part->begin(), part->end());
  }
  if (flags.json) {
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (const v1::Prediction& p : predictions) {
      rows.push_back({{"verdict", v1::Verdict_Name(p.verdict())},
                      {"accepted", p.accepted()},
                      {"reason", p.reason()},
                      {"failed_output", p.failed_output()},
                      {"next_state", p.next_state()},
                      {"next_state_interval", p.next_state_interval()},
                      {"reward", p.reward()},
                      {"reward_interval", p.reward_interval()},
                      {"k", p.k()},
                      {"dof", p.dof()},
                      {"outliers", p.outliers()}});
    }
    PrintJson({{"predictions", std::move(rows)}});
    return absl::OkStatus();
  }
  const std::vector<std::string> names = StateNames(session->options());
  std::vector<std::string> header;
  for (const std::string& name : names) {
    header.push_back(absl::StrCat("pred_", name));
    header.push_back(absl::StrCat("pi_", name));
  }
  for (const char* column : {"pred_reward", "pi_reward", "k", "accepted"}) header.push_back(column);
  CsvWriter out = CsvWriter::ForStream(stdout, header);
  std::vector<std::string> cells;
  for (size_t q = 0; q < predictions.size(); ++q) {
    const v1::Prediction& p = predictions[q];
    const bool answered = p.verdict() != v1::VERDICT_NO_ANSWER;
    cells.clear();
    for (size_t d = 0; d < names.size(); ++d) {
      cells.push_back(answered ? CsvWriter::FormatCell(p.next_state(d), 17) : "");
      cells.push_back(answered ? CsvWriter::FormatCell(p.next_state_interval(d), 17) : "");
    }
    cells.push_back(answered ? CsvWriter::FormatCell(p.reward(), 17) : "");
    cells.push_back(answered ? CsvWriter::FormatCell(p.reward_interval(), 17) : "");
    cells.push_back(absl::StrCat(answered ? p.k() : 0));
    cells.push_back(p.accepted() ? "1" : "0");
    out.TextRow(cells);
    if (!answered) std::cerr << "query " << q + 1 << ": no answer: " << p.reason() << "\n";
  }
  return out.Close();
}

// INVALID_ARGUMENT naming the first flag of the other mode that was given.
absl::Status CheckMode(const PredictFlags& flags) {
  const ModelFlags model_defaults;
  const ServerFlags server_defaults;
  const bool remote = !flags.session.empty();
  const std::pair<const char*, bool> local_only[] = {
      {"--memory", !flags.memory_path.empty()},
      {"--inputs", flags.n_inputs != 0},
      {"--k", flags.model.k != model_defaults.k},
      {"--norm", flags.model.norm != model_defaults.norm},
      {"--confidence", flags.model.confidence != model_defaults.confidence},
      {"--periodic", !flags.model.periodic.empty()},
      {"--outliers", flags.outliers}};
  const std::pair<const char*, bool> remote_only[] = {
      {"--state", !flags.state.empty()},
      {"--action", flags.action >= 0},
      {"--json", flags.json},
      {"--server", flags.server.server != server_defaults.server},
      {"--timeout", flags.server.timeout != server_defaults.timeout},
      {"--token", !flags.server.token.empty()},
      {"--token_file", !flags.server.token_file.empty()},
      {"--tls_ca", !flags.server.tls_ca.empty()},
      {"--tls_cert", !flags.server.tls_cert.empty()},
      {"--tls_key", !flags.server.tls_key.empty()}};
  if (remote) {
    for (const auto& [flag, given] : local_only) {
      if (given) {
        return absl::InvalidArgumentError(absl::StrCat(
            flag, " is for a local --memory; with --session the session's model answers"));
      }
    }
    const bool single = !flags.state.empty() || flags.action >= 0;
    if (flags.queries_path.empty() == !single) {
      return absl::InvalidArgumentError(
          "with --session give either --queries or --state and --action");
    }
    if (single && (flags.state.empty() || flags.action < 0)) {
      return absl::InvalidArgumentError(flags.state.empty() ? "--action needs --state"
                                                            : "--state needs --action");
    }
    return absl::OkStatus();
  }
  for (const auto& [flag, given] : remote_only) {
    if (given) {
      return absl::InvalidArgumentError(absl::StrCat(flag, " asks a session: give --session NAME"));
    }
  }
  for (const auto& [flag, missing] :
       {std::pair<const char*, bool>{"--memory", flags.memory_path.empty()},
        {"--queries", flags.queries_path.empty()},
        {"--inputs", flags.n_inputs == 0}}) {
    if (missing) return absl::InvalidArgumentError(absl::StrCat("missing required flag ", flag));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RunPredict(const std::string& path, absl::Span<const std::string> args) {
  PredictFlags flags;
  FlagParser parser(path,
                    "--memory M.csv --queries Q.csv --inputs N [flags] | --session NAME "
                    "(--queries Q.csv | --state X1,X2,... --action A) [--server HOST:PORT] "
                    "[--json]",
                    kDescription);
  parser.AddString("memory", &flags.memory_path,
                   "local: memory CSV: header row, N input then output columns");
  parser.AddString("queries", &flags.queries_path,
                   "query CSV: header row, the N input columns (local) or the session's state "
                   "dimensions and action (remote)");
  parser.AddInt("inputs", &flags.n_inputs, "local: number N of input columns in the memory CSV",
                NumericRange::AtLeast(1));
  flags.model.Register(&parser);
  parser.AddBool("outliers", &flags.outliers,
                 "local: reject outliers among the neighbours by PRESS (thesis Section 3-3-2)");
  parser.AddString("session", &flags.session, "remote: the dynamemd session whose model answers");
  parser.AddString("state", &flags.state, "remote: one query's state, comma-separated");
  parser.AddInt("action", &flags.action, "remote: one query's action index (with --state)",
                NumericRange::AtLeast(0));
  flags.server.Register(&parser);
  parser.AddBool("json", &flags.json, "remote: print one JSON object instead of CSV");
  absl::StatusOr<bool> run = parser.ParseOrHelp(args, std::cout);
  if (!run.ok() || !*run) return run.status();
  if (absl::Status s = CheckMode(flags); !s.ok()) return s;
  return flags.session.empty() ? LocalPredict(flags) : RemotePredict(flags);
}

}  // namespace dynamem
