dynamem_test(csv_test SOURCES csv_test.cc LIBS dynamem_cli_support)
dynamem_test(flag_parser_test SOURCES flag_parser_test.cc LIBS dynamem_cli_support)
dynamem_test(model_flags_test SOURCES model_flags_test.cc LIBS dynamem_cli_support)
# End-to-end: runs the real binary, whose path is compiled in.
dynamem_test(dynamem_cli_test E2E SOURCES dynamem_cli_test.cc LIBS dynamem_cli_support)
target_compile_definitions(dynamem_cli_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(dynamem_cli_test dynamem)
# The session commands' helpers, without a server.
dynamem_test(server_flags_test SOURCES server_flags_test.cc LIBS dynamem_cli_commands)
# Remote commands and `dynamem train` end to end against the real dynamemd, started from the
# build tree's bin/ next to the test.
foreach(test remote_train_test remote_cli_test)
  dynamem_test(${test} E2E SOURCES ${test}.cc LIBS dynamem_cli_commands)
  target_compile_definitions(${test} PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
  add_dependencies(${test} dynamem dynamemd)
endforeach()
# `dynamem import --csv` with and without its ending column, through the real dynamemd.
dynamem_test(import_csv_ending_test E2E SOURCES import_csv_ending_test.cc LIBS dynamem_client)
target_compile_definitions(import_csv_ending_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(import_csv_ending_test dynamem dynamemd)
