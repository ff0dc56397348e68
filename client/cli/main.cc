// The `dynamem` command-line tool: a table of subcommands; every error becomes one line on
// stderr and exit status 2.
#include <iostream>
#include <string>
#include <vector>

#include "client/cli/command.h"
#include "client/cli/predict_command.h"
#include "client/cli/session_commands.h"
#include "client/cli/train_command.h"
#include "client/lab/lab_commands.h"

int main(int argc, char** argv) {
  const std::vector<dynamem::Command> commands = {
      {"lab",
       "reproduce the thesis' experiments (llr-1d, two-link, model-study, pendulum, "
       "pendulum-probe)",
       [](const std::string& path, absl::Span<const std::string> args) {
         return dynamem::Dispatch(path, dynamem::LabCommands(), args);
       },
       /*is_group=*/true},
      {"predict", "predict from a memory CSV, or from a session's model (--session)",
       dynamem::RunPredict},
      {"train", "learn a simulated pendulum or two-link arm through dynamemd", dynamem::RunTrain},
      {"sessions", "list the sessions of dynamemd", dynamem::RunSessions},
      {"stats", "print a session's counters (--json)", dynamem::RunStats},
      {"leadin", "print the lead-in states of a target state", dynamem::RunLeadIn},
      {"snapshot", "create, list, restore or delete snapshots of sessions",
       [](const std::string& path, absl::Span<const std::string> args) {
         return dynamem::Dispatch(path, dynamem::SnapshotCommands(), args);
       },
       /*is_group=*/true},
      {"export", "write a session to a file", dynamem::RunExport},
      {"import", "add a CSV of transitions to a session, or read an exported file",
       dynamem::RunImport},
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
