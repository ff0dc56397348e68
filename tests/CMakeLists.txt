# The tests are held to the warnings of the code they test (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})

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
  # NO_PRETTY_VALUES: a case is named by its index or its name generator, not by GoogleTest's
  # print of its parameter, which for a struct is its bytes (padding included) and changes from
  # build to build.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES PROPERTIES LABELS ${label})
endfunction()

add_subdirectory(core/approx)
add_subdirectory(core/memory)
add_subdirectory(core/model)
add_subdirectory(core/rl)
add_subdirectory(core/sim)
add_subdirectory(core/util)
add_subdirectory(client)
add_subdirectory(proto/convert)
add_subdirectory(server)

# The Python client (client/python/tests/test_NAME.py as python_NAME) against the real dynamemd
# and `dynamem` CLI, with the package of build/python on Debian's /usr/bin/python3. The longest
# (python_pendulum, a trained swing-up) takes about 15 s alone; the bound leaves room for a
# machine busy with other builds.
foreach(name client control_loop session_file errors pendulum auth ingest)
  add_test(NAME python_${name}
    COMMAND /usr/bin/python3 -m unittest -v test_${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/client/python/tests)
  set_tests_properties(python_${name} PROPERTIES
    TIMEOUT 300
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

# The container's entrypoint and health check (deploy/docker/) without a container: Docker does
# not run on the build machines.
add_test(NAME docker_entrypoint_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/deploy/docker_entrypoint_test.sh ${PROJECT_SOURCE_DIR}
          $<TARGET_FILE:dynamemd>)
set_tests_properties(docker_entrypoint_test PROPERTIES LABELS e2e TIMEOUT 90)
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

# No function of the shipped code or of its tests over 80 lines (CONTRIBUTING.md):
# deploy/long_functions.py lists any that is, and fails.
add_test(NAME long_functions
  COMMAND /usr/bin/python3 deploy/long_functions.py --check core proto server client tests
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(long_functions PROPERTIES LABELS unit TIMEOUT 60)
