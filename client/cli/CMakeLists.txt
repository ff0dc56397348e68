# dynamem_cli_support: the CLI's building blocks (flag parser, CSV reader/writer, subcommand
# table, model flags); the lab experiments build on it.
add_library(dynamem_cli_support STATIC
  command.cc
  csv.cc
  flag_parser.cc
  model_flags.cc)
target_link_libraries(dynamem_cli_support PUBLIC dynamem_core PRIVATE csv)

# dynamem_cli_commands: the commands beside `lab`: predict (local, or a session's model), train
# and the session commands over the client library; the training simulators take the lab's
# seeds. The executable `dynamem` is main.cc over both.
add_library(dynamem_cli_commands STATIC
  predict_command.cc
  server_flags.cc
  session_commands.cc
  shard_commands.cc
  train_command.cc
  train_simulators.cc)
target_link_libraries(dynamem_cli_commands PUBLIC dynamem_cli_support dynamem_lab dynamem_client
  dynamem_wire nlohmann_json::nlohmann_json)

add_executable(dynamem main.cc)
target_link_libraries(dynamem PRIVATE dynamem_cli_commands dynamem_lab dynamem_cli_support)

# The train curve's plot script, next to the binary and the lab's dynamem_plot.py it imports.
configure_file(dynamem_train_plot.py ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/dynamem_train_plot.py
  COPYONLY)
