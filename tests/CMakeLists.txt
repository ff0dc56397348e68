# Every test is labelled either `unit` (in process) or `e2e` (it starts dynamemd or another
# program: the CLI, haproxy, litestream, a shell script), so that `ctest -L unit` and
# `ctest -L e2e` split the suite; ctest_labels (below) fails on a test with neither or both.
# dynamem_test(NAME [E2E] SOURCES... [LIBS ...]): one GoogleTest binary in build/bin, registered
# with CTest, labelled e2e with E2E and unit otherwise.
function(dynamem_test name)
  cmake_parse_arguments(ARG "E2E" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gmock GTest::gtest_main)
  set(label unit)
  if(ARG_E2E)
    set(label e2e)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${label})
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
dynamem_test(service_test E2E SOURCES server/service_test.cc LIBS dynamem_wire dynamem_proto)
add_dependencies(service_test dynamemd)
# --check, quarantine, RepairSession and the export chunks' checksums through dynamemd.
dynamem_test(integrity_daemon_test E2E SOURCES server/integrity_daemon_test.cc
  LIBS dynamem_wire dynamem_proto SQLite::SQLite3)
add_dependencies(integrity_daemon_test dynamemd)
# Sessions over a real Store, in process (what the service tests cannot time).
dynamem_test(session_manager_test SOURCES server/session_manager_test.cc server/store_fault_vfs.cc
  LIBS dynamem_server SQLite::SQLite3)

# Tokens, roles and session patterns: the token file's rules in process (every RPC through the
# real daemon over TLS is tests/client/auth_test.cc).
dynamem_test(auth_rules_test SOURCES server/auth_rules_test.cc LIBS dynamem_server)

# The event log's rate limit on a fake clock (the daemon's refusals through it: the ops test).
dynamem_test(log_limiter_test SOURCES server/log_limiter_test.cc LIBS dynamem_ops)

# Bad requests of every kind against the real daemon, seeded (DYNAMEM_STORM_SEED): no crash, no
# wrong status, no lost data.
dynamem_test(service_storm_test E2E SOURCES server/service_storm_test.cc
  LIBS dynamem_wire dynamem_proto)
add_dependencies(service_storm_test dynamemd)

# The service's LearningQueue: its order, and its bounded queue (the caller runs past it).
dynamem_test(learning_queue_test SOURCES server/learning_queue_test.cc LIBS dynamem_server)

# The daemon's limits (the database file, sessions, allocation failure, messages, streams,
# planning time) through the real daemon.
dynamem_test(limits_test E2E SOURCES server/limits_test.cc LIBS dynamem_wire dynamem_proto)
add_dependencies(limits_test dynamemd)
# A session's default and maximum capacity, and another client's steps and batches cutting a
# long plan, through the real daemon.
dynamem_test(capacity_test E2E SOURCES server/capacity_test.cc LIBS dynamem_wire dynamem_proto)
add_dependencies(capacity_test dynamemd)
dynamem_test(plan_cut_test E2E SOURCES server/plan_cut_test.cc LIBS dynamem_wire dynamem_proto)
add_dependencies(plan_cut_test dynamemd)
# A bounded load through the real daemon: Control loops at 100 Hz, Ingest, Predict, snapshots,
# idle streams and an abusive client; p50/p99 per RPC and the RSS printed. Short by default;
# DYNAMEM_LOAD_CLIENTS / DYNAMEM_LOAD_IDLE_STREAMS / DYNAMEM_LOAD_SECONDS for the full size.
dynamem_test(load_test E2E SOURCES server/load_test.cc
  LIBS dynamem_core dynamem_wire dynamem_proto)
add_dependencies(load_test dynamemd)

# The Python client (client/python/tests/test_NAME.py as python_NAME) against the real dynamemd
# and `dynamem` CLI, with the package of build/python on Debian's /usr/bin/python3.
foreach(name client control_loop session_file errors pendulum auth ingest)
  add_test(NAME python_${name}
    COMMAND /usr/bin/python3 -m unittest -v test_${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/client/python/tests)
  set_tests_properties(python_${name} PROPERTIES
    TIMEOUT 60
    LABELS "e2e;python"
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

# The daemon's operations side (tests/server/ops_test.py): the metrics endpoint checked by
# promtool (Debian's prometheus; the test skips without it) and the event log, through the real
# dynamemd and the Python client.
add_test(NAME ops
  COMMAND /usr/bin/python3 -m unittest -v ops_test
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/server)
set_tests_properties(ops PROPERTIES
  TIMEOUT 120
  LABELS "e2e;python"
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python:${PROJECT_SOURCE_DIR}/client/python/tests;DYNAMEM_BIN=${PROJECT_BINARY_DIR}/bin")

# The container's entrypoint and health check (deploy/docker/) without a container: Docker does
# not run on the build machines.
add_test(NAME docker_entrypoint_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/docker_entrypoint_test.sh ${PROJECT_SOURCE_DIR}
          $<TARGET_FILE:dynamemd>)
set_tests_properties(docker_entrypoint_test PROPERTIES LABELS e2e TIMEOUT 90)
# The replica mapping against a bitwise CRC-32 and HAProxy's values.
dynamem_test(replica_test SOURCES proto/replica_test.cc LIBS dynamem_wire)
# The place SetReplica records beside the database, and the precedence against the flags.
dynamem_test(replica_record_test SOURCES server/replica_record_test.cc LIBS dynamem_server)
# Sharding (docs/scaling.md): 3 then 4 real dynamemd replicas behind the real HAProxy
# (deploy/haproxy), with `dynamem rebalance`, and 3 shrunk to 2; a place set by SetReplica
# across restarts. Skipped when haproxy is not installed.
add_executable(sharding_e2e_test sharding/sharding_e2e_test.cc)
target_link_libraries(sharding_e2e_test PRIVATE dynamem_client dynamem_wire GTest::gtest
  GTest::gtest_main)
target_compile_definitions(sharding_e2e_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>"
  DYNAMEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(sharding_e2e_test dynamemd dynamem)
add_test(NAME sharding_e2e COMMAND sharding_e2e_test)
set_tests_properties(sharding_e2e PROPERTIES LABELS e2e TIMEOUT 240
  SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]")
# deploy/k8s: every manifest parsed (python3-yaml), the fields that must agree checked, the
# proxy's ConfigMap regenerated and validated by haproxy -c.
add_test(NAME k8s_manifests
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/k8s_manifests_test.py)
set_tests_properties(k8s_manifests PROPERTIES LABELS e2e TIMEOUT 60)

# No test without its label: every test of `ctest -N` is labelled unit or e2e, not both.
add_test(NAME ctest_labels
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/ctest_labels_test.py ${CMAKE_CTEST_COMMAND}
          ${PROJECT_BINARY_DIR})
set_tests_properties(ctest_labels PROPERTIES LABELS unit TIMEOUT 60)
