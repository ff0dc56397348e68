# Held to the warnings of core/ (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})
dynamem_test(student_t_test SOURCES student_t_test.cc LIBS dynamem_core)
dynamem_test(linear_fit_test SOURCES linear_fit_test.cc LIBS dynamem_core)
dynamem_test(llr_model_test SOURCES llr_model_test.cc LIBS dynamem_core)
dynamem_test(transition_model_test SOURCES transition_model_test.cc LIBS dynamem_core)
