// `dynamem predict`: answers queries from a memory given as CSV files, printing the LLR
// prediction and its interval per output as CSV on stdout. Stateless; see RunPredict.
#ifndef DYNAMEM_CLIENT_CLI_PREDICT_COMMAND_H_
#define DYNAMEM_CLIENT_CLI_PREDICT_COMMAND_H_

#include <string>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace dynamem {

// The command's entry for the subcommand table (client/cli/command.h).
absl::Status RunPredict(const std::string& path, absl::Span<const std::string> args);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_PREDICT_COMMAND_H_
