dynamem_test(csv_test SOURCES csv_test.cc LIBS dynamem_cli_support)
dynamem_test(flag_parser_test SOURCES flag_parser_test.cc LIBS dynamem_cli_support)
dynamem_test(model_flags_test SOURCES model_flags_test.cc LIBS dynamem_cli_support)
# End-to-end: runs the real binary, whose path is compiled in.
dynamem_test(dynamem_cli_test E2E SOURCES dynamem_cli_test.cc LIBS dynamem_cli_support)
target_compile_definitions(dynamem_cli_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(dynamem_cli_test dynamem)
dynamem_test(lab_pendulum_test E2E SOURCES lab_pendulum_test.cc LIBS dynamem_cli_support)
target_compile_definitions(lab_pendulum_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(lab_pendulum_test dynamem)
# The session commands' helpers, without a server.
dynamem_test(server_flags_test SOURCES server_flags_test.cc LIBS dynamem_cli_commands)
# The client library's export file format, without a server.
dynamem_test(session_file_test SOURCES session_file_test.cc LIBS dynamem_client)
# The v1 contract (error details, defaults for any robot, client ids, request ids, pagination)
# through the client library and the real daemon.
dynamem_test(api_contract_test E2E SOURCES api_contract_test.cc LIBS dynamem_client dynamem_wire)
add_dependencies(api_contract_test dynamemd)
# The daemon killed with SIGKILL at random moments (DYNAMEM_CRASH_SEED) and restarted, at least
# 50 times (DYNAMEM_CRASH_CYCLES), under two ControlLoops and two IngestStreams of the client
# library: no acknowledged transition lost or stored twice.
add_executable(crash_loop_test crash_loop_test.cc)
target_link_libraries(crash_loop_test PRIVATE dynamem_client dynamem_wire GTest::gtest
  GTest::gtest_main)
add_dependencies(crash_loop_test dynamemd)
add_test(NAME crash_loop_test COMMAND crash_loop_test)
set_tests_properties(crash_loop_test PROPERTIES LABELS e2e TIMEOUT 600)
# Backups (`dynamem backup`, `dynamemd --restore_backup`) and Litestream under the traffic of
# acked_traffic.h, and a full tmpfs (as root): nothing acknowledged lost. Skips what this machine
# cannot do (no litestream, no mount) with the reason.
dynamem_test(reliability_test E2E SOURCES reliability_test.cc LIBS dynamem_client dynamem_wire)
target_compile_definitions(reliability_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(reliability_test dynamemd dynamem)
# End-to-end against the real dynamemd, started from the build tree's bin/ next to the test.
foreach(test remote_train_test remote_cli_test client_library_test)
  dynamem_test(${test} E2E SOURCES ${test}.cc LIBS dynamem_cli_commands)
  target_compile_definitions(${test} PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
  add_dependencies(${test} dynamem)
  if(TARGET dynamemd)
    add_dependencies(${test} dynamemd)
  endif()
endforeach()
# `dynamem import --csv` with and without its ending column, through the real dynamemd.
dynamem_test(import_csv_ending_test E2E SOURCES import_csv_ending_test.cc LIBS dynamem_client)
target_compile_definitions(import_csv_ending_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(import_csv_ending_test dynamem dynamemd)
# Classic control (cart-pole, mountain car) learned through the real dynamemd with the defaults
# of new sessions, by SARSA, Dyna and PS (DYNAMEM_LEARNING_LONG=1: 10 seeds instead of 2).
dynamem_test(classic_control_daemon_test E2E SOURCES classic_control_daemon_test.cc
  LIBS dynamem_client dynamem_core)
add_dependencies(classic_control_daemon_test dynamemd)
# Tokens, roles and TLS end to end: every RPC against every kind of caller through the client
# library, the CLI and the real daemon over TLS (certificates made with the openssl command at
# test time).
dynamem_test(auth_test E2E SOURCES auth_test.cc LIBS dynamem_cli_commands dynamem_client)
target_compile_definitions(auth_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(auth_test dynamemd dynamem)
