# Held to the warnings of core/ (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})
dynamem_test(tile_coder_test SOURCES tile_coder_test.cc LIBS dynamem_core)
dynamem_test(linear_q_function_test SOURCES linear_q_function_test.cc LIBS dynamem_core)
