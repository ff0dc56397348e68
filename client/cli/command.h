// The subcommand table of the `dynamem` CLI. A command is a name, a one-line summary and a
// function from its arguments to a Status; groups (`dynamem lab ...`) are commands that dispatch
// into a table of their own. New subcommands (train, sessions, snapshot, ...) are one more entry.
// Plain values; no state shared between invocations.
#ifndef DYNAMEM_CLIENT_CLI_COMMAND_H_
#define DYNAMEM_CLIENT_CLI_COMMAND_H_

#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace dynamem {

struct Command {
  std::string name;
  std::string summary;
  // Receives the full command path for messages (e.g. "dynamem lab llr-1d") and the arguments
  // after the command name.
  std::function<absl::Status(const std::string& path, absl::Span<const std::string> args)> run;
  // A group dispatches to its own table, whose commands prefix their errors themselves.
  bool is_group = false;
};

// Runs the command that args[0] names from `table`. With no argument, --help, -h or `help` it
// prints the table to stdout; an unknown name is INVALID_ARGUMENT listing the known names. Errors
// of a (non-group) command come back prefixed with its path: "dynamem predict: --k must be ...".
absl::Status Dispatch(const std::string& path, const std::vector<Command>& table,
                      absl::Span<const std::string> args);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_COMMAND_H_
