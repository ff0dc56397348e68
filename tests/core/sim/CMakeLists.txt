dynamem_test(integrator_test SOURCES integrator_test.cc LIBS dynamem_core)
dynamem_test(two_link_arm_test SOURCES two_link_arm_test.cc LIBS dynamem_core)
dynamem_test(random_input_test SOURCES random_input_test.cc LIBS dynamem_core)
