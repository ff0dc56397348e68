// The `dynamem` commands that talk to a dynamemd session (besides `train` and `predict`):
// sessions, stats, leadin, snapshot create|list|restore|delete, export, import and backup. Each
// parses its flags (--server, --timeout and its own), makes the calls and prints the answer as
// text, CSV or, with --json, one JSON object. Errors are one line naming the flag, the file, the
// row or the server's field. Stateless; see client/cli/command.h for the table they go into.
#ifndef DYNAMEM_CLIENT_CLI_SESSION_COMMANDS_H_
#define DYNAMEM_CLIENT_CLI_SESSION_COMMANDS_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "client/cli/command.h"

namespace dynamem {

absl::Status RunSessions(const std::string& path, absl::Span<const std::string> args);
absl::Status RunStats(const std::string& path, absl::Span<const std::string> args);
absl::Status RunLeadIn(const std::string& path, absl::Span<const std::string> args);
absl::Status RunExport(const std::string& path, absl::Span<const std::string> args);
absl::Status RunImport(const std::string& path, absl::Span<const std::string> args);
absl::Status RunRepair(const std::string& path, absl::Span<const std::string> args);
// The `dynamem snapshot` group: create, list, restore, delete.
std::vector<Command> SnapshotCommands();
// `dynamem backup`: a consistent copy of the daemon's whole database into a file.
absl::Status RunBackup(const std::string& path, absl::Span<const std::string> args);

}  // namespace dynamem

#endif  // DYNAMEM_CLIENT_CLI_SESSION_COMMANDS_H_
