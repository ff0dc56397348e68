// `dynamem train`: drives a simulated system (the DCSC pendulum or the two-link arm) through a
// dynamemd session, trial after trial, as `dynamem lab pendulum` drives its in-process agent;
// prints the progress and writes the learning curve as CSV and PNG. Stateless between
// invocations except for the session, which the server keeps: a second run continues it.
#ifndef DYNAMEM_CLIENT_CLI_TRAIN_COMMAND_H_
#define DYNAMEM_CLIENT_CLI_TRAIN_COMMAND_H_

#include <string>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace dynamem {

// The command's entry for the subcommand table (client/cli/command.h).
absl::Status RunTrain(const std::string& path, absl::Span<const std::string> args);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_TRAIN_COMMAND_H_
