#include "client/cli/command.h"

#include <iostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace dynamem {
namespace {

void PrintTable(const std::string& path, const std::vector<Command>& table) {
  std::cout << "usage: " << path << " COMMAND [FLAGS]   (" << path << " COMMAND --help)\n\n"
            << "commands:\n";
  for (const Command& command : table) {
    std::cout << absl::StrFormat("  %-14s %s\n", command.name, command.summary);
  }
}

}  // namespace

absl::Status Dispatch(const std::string& path, const std::vector<Command>& table,
                      absl::Span<const std::string> args) {
  if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    PrintTable(path, table);
    return absl::OkStatus();
  }
  std::string names;
  for (const Command& command : table) {
    if (command.name == args[0]) {
      const std::string command_path = absl::StrCat(path, " ", command.name);
      absl::Status status = command.run(command_path, args.subspan(1));
      if (status.ok() || command.is_group) return status;
      return absl::Status(status.code(), absl::StrCat(command_path, ": ", status.message()));
    }
    absl::StrAppend(&names, names.empty() ? "" : ", ", command.name);
  }
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": unknown command '", args[0], "' (commands: ", names, ")"));
}

}  // namespace dynamem
