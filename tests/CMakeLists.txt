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
add_subdirectory(client)
