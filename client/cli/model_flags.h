// The model flags shared by `dynamem predict` and `dynamem lab model-study` (--k, --norm,
// --confidence, --periodic) and their translation into MemoryOptions and LlrOptions for a CSV
// whose columns have been split into inputs and outputs. Plain values and free functions.
//
// --periodic is a comma-separated list of COL:PERIOD[:REF]. COL names a CSV column by its header
// name; a COL that is not a header name but an integer is a 0-based index into the CSV's columns.
// PERIOD is a number > 0, optionally followed by "pi" ("2pi" = 6.28318...). A periodic input
// wraps in the distance measure; a periodic output is predicted across its seam, relative to the
// input column REF when given (e.g. next_theta:2pi:theta), else to the nearest neighbour's value.
#ifndef DYNAMEM_CLIENT_CLI_MODEL_FLAGS_H_
#define DYNAMEM_CLIENT_CLI_MODEL_FLAGS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/cli/csv.h"
#include "client/cli/flag_parser.h"
#include "core/memory/memory.h"
#include "core/model/llr_model.h"

namespace dynamem {

struct ModelFlags {
  int k = 5;
  std::string norm = "l1";
  double confidence = 0.95;
  std::string periodic;

  // Declares --k, --norm, --confidence and --periodic on `parser` (defaults: the fields' values).
  void Register(FlagParser* parser);
};

struct ModelSetup {
  MemoryOptions memory;
  LlrOptions llr;
  // Per output: its period when periodic (errors are then measured the shorter way round), else 0.
  std::vector<double> output_periods;
};

// Resolves a column given by name or 0-based index (see above). `flag` prefixes the message.
absl::StatusOr<int> ResolveColumn(const CsvTable& table, const std::string& text,
                                  const std::string& flag);

// Builds the options for a model whose inputs are `inputs` and outputs `outputs` (column indices
// of `table`). INVALID_ARGUMENT naming the flag for a bad --norm or --periodic entry.
absl::StatusOr<ModelSetup> MakeModelSetup(const ModelFlags& flags, const CsvTable& table,
                                          const std::vector<int>& inputs,
                                          const std::vector<int>& outputs);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_MODEL_FLAGS_H_
