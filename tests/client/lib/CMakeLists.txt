# The client library's export file format, without a server.
dynamem_test(session_file_test SOURCES session_file_test.cc LIBS dynamem_client)
# The library against the real dynamemd (its fixture runs the real `dynamem` binary too).
dynamem_test(client_library_test E2E SOURCES client_library_test.cc LIBS dynamem_cli_commands)
target_compile_definitions(client_library_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(client_library_test dynamem dynamemd)
# The v1 contract (error details, defaults for any robot, client ids, request ids, pagination)
# through the client library and the real daemon.
dynamem_test(api_contract_test E2E SOURCES api_contract_test.cc LIBS dynamem_client dynamem_wire)
add_dependencies(api_contract_test dynamemd)
# Tokens, roles and TLS end to end: every RPC against every kind of caller through the client
# library, the CLI and the real daemon over TLS (certificates made with the openssl command at
# test time).
dynamem_test(auth_test E2E SOURCES auth_test.cc LIBS dynamem_cli_commands dynamem_client)
target_compile_definitions(auth_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(auth_test dynamemd dynamem)
# The daemon killed with SIGKILL at random moments (DYNAMEM_CRASH_SEED) and restarted, at least
# 50 times (DYNAMEM_CRASH_CYCLES), under two ControlLoops and two IngestStreams of the client
# library (acked_traffic.h): no acknowledged transition lost or stored twice.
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

# Classic control (cart-pole, mountain car) learned through the real dynamemd with the defaults
# of new sessions, by SARSA, Dyna and PS (DYNAMEM_LEARNING_LONG=1: 10 seeds instead of 2).
dynamem_test(classic_control_daemon_test E2E SOURCES classic_control_daemon_test.cc
  LIBS dynamem_client dynamem_core)
add_dependencies(classic_control_daemon_test dynamemd)
# Seeded bit flips in dynamemd's database, WAL and export files, each served by the real daemon
# and compared with the undamaged copy: harmless or detected, never silent (DYNAMEM_FLIPS).
dynamem_test(corruption_daemon_test E2E SOURCES corruption_daemon_test.cc
  LIBS dynamem_client dynamem_wire)
add_dependencies(corruption_daemon_test dynamemd)
