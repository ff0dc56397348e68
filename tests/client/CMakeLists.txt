dynamem_test(csv_test SOURCES csv_test.cc LIBS dynamem_cli)
dynamem_test(flag_parser_test SOURCES flag_parser_test.cc LIBS dynamem_cli)
dynamem_test(model_flags_test SOURCES model_flags_test.cc LIBS dynamem_cli)
# End-to-end: runs the real binary, whose path is compiled in.
dynamem_test(dynamem_cli_test SOURCES dynamem_cli_test.cc LIBS dynamem_cli)
target_compile_definitions(dynamem_cli_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(dynamem_cli_test dynamem)
