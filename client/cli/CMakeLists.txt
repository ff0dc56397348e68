# dynamem_cli: the CLI's building blocks (flag parser, CSV reader/writer, subcommand table,
# predict); the `dynamem` binary adds the lab experiments and main.
add_library(dynamem_cli STATIC
  command.cc
  csv.cc
  flag_parser.cc
  model_flags.cc
  predict_command.cc)
target_link_libraries(dynamem_cli PUBLIC dynamem_core)

add_executable(dynamem main.cc)
target_link_libraries(dynamem PRIVATE dynamem_lab dynamem_cli)
