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
# proto/convert: dynamem_wire's conversions, both ways.
dynamem_test(convert_test SOURCES proto/convert_test.cc LIBS dynamem_wire)
dynamem_test(round_trip_test SOURCES proto/round_trip_test.cc LIBS dynamem_wire)
# server/store: the SQLite store, with a fault-injecting VFS (links SQLite itself to inspect
# and damage the file).
dynamem_test(store_test SOURCES server/store_test.cc server/store_fault_vfs.cc
  LIBS dynamem_store SQLite::SQLite3)

# The service through its real API: starts build/bin/dynamemd.
dynamem_test(service_test SOURCES server/service_test.cc LIBS dynamem_wire dynamem_proto)
add_dependencies(service_test dynamemd)
# Sessions over a real Store, in process (what the service tests cannot time).
dynamem_test(session_manager_test SOURCES server/session_manager_test.cc server/store_fault_vfs.cc
  LIBS dynamem_server SQLite::SQLite3)

# Tokens, roles and session patterns: the token file's rules in process (every RPC through the
# real daemon over TLS is tests/client/auth_test.cc).
dynamem_test(auth_rules_test SOURCES server/auth_rules_test.cc LIBS dynamem_server)

# Bad requests of every kind against the real daemon, seeded (DYNAMEM_STORM_SEED): no crash, no
# wrong status, no lost data.
dynamem_test(service_storm_test SOURCES server/service_storm_test.cc LIBS dynamem_wire dynamem_proto)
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

# The API's contract: buf's lint rules (buf.yaml) and no breaking change against the released
# API (proto/released/dynamem-v1.binpb). deploy/install-deps.sh installs buf.
find_program(BUF_EXECUTABLE buf)
if(BUF_EXECUTABLE)
  add_test(NAME proto_lint COMMAND ${BUF_EXECUTABLE} lint
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  add_test(NAME proto_breaking
    COMMAND ${BUF_EXECUTABLE} breaking --against proto/released/dynamem-v1.binpb
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
else()
  add_test(NAME proto_lint COMMAND ${CMAKE_COMMAND} -E echo
    "buf is not installed: deploy/install-deps.sh installs it")
  set_tests_properties(proto_lint PROPERTIES WILL_FAIL TRUE)
endif()
set_tests_properties(proto_lint PROPERTIES LABELS unit)
if(TEST proto_breaking)
  set_tests_properties(proto_breaking PROPERTIES LABELS unit)
endif()

# deploy/: the systemd unit as systemd-analyze reads it, and the daemon on its command line.
add_test(NAME systemd_unit_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/systemd_unit_test.sh ${PROJECT_SOURCE_DIR}
          $<TARGET_FILE:dynamemd>)
set_tests_properties(systemd_unit_test PROPERTIES LABELS e2e SKIP_RETURN_CODE 77 TIMEOUT 60)
# The installed package used by a project of its own, through find_package and pkg-config
# (not in a sanitizer build: its libraries would need the sanitizers' runtime in that project).
if(NOT DYNAMEM_SANITIZE)
  add_test(NAME install_test
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/install_test.sh ${PROJECT_SOURCE_DIR}
            ${PROJECT_BINARY_DIR})
  set_tests_properties(install_test PROPERTIES LABELS e2e TIMEOUT 300)
endif()
