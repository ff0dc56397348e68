// The `dynamem` command-line tool: a table of subcommands; every error becomes one line on
// stderr and exit status 2.
#include <iostream>
#include <string>
#include <vector>

#include "client/cli/command.h"
#include "client/cli/predict_command.h"
#include "client/lab/lab_commands.h"

int main(int argc, char** argv) {
  const std::vector<dynamem::Command> commands = {
      {"lab", "reproduce the thesis' experiments (llr-1d, two-link, model-study, pendulum)",
       [](const std::string& path, absl::Span<const std::string> args) {
         return dynamem::Dispatch(path, dynamem::LabCommands(), args);
       },
       /*is_group=*/true},
      {"predict", "predict outputs for query rows from a memory CSV (LLR with intervals)",
       dynamem::RunPredict},
  };
  const std::vector<std::string> args(argv + 1, argv + argc);
  const absl::Status status = dynamem::Dispatch("dynamem", commands, args);
  std::cout.flush();
  if (!status.ok()) {
    std::cerr << status.message() << "\n";
    return 2;
  }
  return 0;
}
