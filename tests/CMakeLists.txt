# dynamem_test(NAME SOURCES... [LIBS ...]): one GoogleTest binary in build/bin, registered with CTest.
function(dynamem_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gmock GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)
endfunction()

add_subdirectory(core/approx)
add_subdirectory(core/memory)
add_subdirectory(core/model)
add_subdirectory(core/rl)
add_subdirectory(core/sim)
add_subdirectory(core/util)
add_subdirectory(client)
# server/store: the SQLite store, with a fault-injecting VFS (links SQLite itself to inspect
# and damage the file).
dynamem_test(store_test SOURCES server/store_test.cc server/store_fault_vfs.cc
  LIBS dynamem_store SQLite::SQLite3)

# The service through its real API: starts build/bin/dynamemd.
dynamem_test(service_test SOURCES server/service_test.cc LIBS dynamem_commands dynamem_proto)
add_dependencies(service_test dynamemd)
# The v1 contract (error details, defaults for any robot, client ids, request ids, pagination)
# through the real daemon.
dynamem_test(api_contract_test SOURCES server/api_contract_test.cc LIBS dynamem_client)
add_dependencies(api_contract_test dynamemd)
# Sessions over a real Store, in process (what the service tests cannot time).
dynamem_test(session_manager_test SOURCES server/session_manager_test.cc server/store_fault_vfs.cc
  LIBS dynamem_server dynamem_commands SQLite::SQLite3)

# Tokens, roles, session patterns and TLS: the token file's rules in process, then every RPC
# against every kind of caller through the real daemon over TLS (certificates made with the
# openssl command at test time).
dynamem_test(auth_rules_test SOURCES server/auth_rules_test.cc LIBS dynamem_server)
dynamem_test(auth_test SOURCES server/auth_test.cc LIBS dynamem_commands dynamem_client)
target_compile_definitions(auth_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(auth_test dynamemd dynamem)

# Bad requests of every kind against the real daemon, seeded (DYNAMEM_STORM_SEED): no crash, no
# wrong status, no lost data.
dynamem_test(service_storm_test SOURCES server/service_storm_test.cc LIBS dynamem_commands dynamem_proto)
add_dependencies(service_storm_test dynamemd)

# The Python client (client/python/tests/test_NAME.py as python_NAME) against the real dynamemd
# and `dynamem` CLI, with the package of build/python on Debian's /usr/bin/python3.
foreach(name client control_loop session_file errors pendulum auth)
  add_test(NAME python_${name}
    COMMAND /usr/bin/python3 -m unittest -v test_${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/client/python/tests)
  set_tests_properties(python_${name} PROPERTIES
    TIMEOUT 60
    LABELS python
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python:${PROJECT_SOURCE_DIR}/client/python/examples;DYNAMEM_BIN=${PROJECT_BINARY_DIR}/bin")
endforeach()
