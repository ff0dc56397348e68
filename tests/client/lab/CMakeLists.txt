dynamem_test(lab_pendulum_test E2E SOURCES lab_pendulum_test.cc LIBS dynamem_cli_support)
target_compile_definitions(lab_pendulum_test PRIVATE DYNAMEM_BINARY="$<TARGET_FILE:dynamem>")
add_dependencies(lab_pendulum_test dynamem)
