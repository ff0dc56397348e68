dynamem_test(csv_test SOURCES csv_test.cc LIBS dynamem_cli)
dynamem_test(flag_parser_test SOURCES flag_parser_test.cc LIBS dynamem_cli)
dynamem_test(model_flags_test SOURCES model_flags_test.cc LIBS dynamem_cli)
# End-to-end: runs the real binary, whose path is compiled in.
dynamem_test(dynamem_cli_test SOURCES dynamem_cli_test.cc LIBS dynamem_cli)
target_compile_definitions(dynamem_cli_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(dynamem_cli_test dynamem)
dynamem_test(lab_pendulum_test SOURCES lab_pendulum_test.cc LIBS dynamem_cli)
target_compile_definitions(lab_pendulum_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(lab_pendulum_test dynamem)
# The session commands' helpers, without a server.
dynamem_test(server_flags_test SOURCES server_flags_test.cc LIBS dynamem_commands)
# The client library's export file format, without a server.
dynamem_test(session_file_test SOURCES session_file_test.cc LIBS dynamem_client)
# End-to-end against the real dynamemd, started from the build tree's bin/ next to the test.
foreach(test remote_train_test remote_cli_test client_library_test)
  dynamem_test(${test} SOURCES ${test}.cc LIBS dynamem_commands)
  target_compile_definitions(${test} PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
  add_dependencies(${test} dynamem)
  if(TARGET dynamemd)
    add_dependencies(${test} dynamemd)
  endif()
endforeach()
