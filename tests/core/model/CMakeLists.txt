dynamem_test(student_t_test SOURCES student_t_test.cc LIBS dynamem_core)
dynamem_test(linear_fit_test SOURCES linear_fit_test.cc LIBS dynamem_core)
dynamem_test(llr_model_test SOURCES llr_model_test.cc LIBS dynamem_core)
dynamem_test(transition_model_test SOURCES transition_model_test.cc LIBS dynamem_core)
