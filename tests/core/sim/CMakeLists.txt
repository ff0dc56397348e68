# Held to the warnings of core/ (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})
dynamem_test(integrator_test SOURCES integrator_test.cc LIBS dynamem_core)
dynamem_test(two_link_arm_test SOURCES two_link_arm_test.cc LIBS dynamem_core)
dynamem_test(random_input_test SOURCES random_input_test.cc LIBS dynamem_core)
dynamem_test(pendulum_test SOURCES pendulum_test.cc LIBS dynamem_core)
dynamem_test(two_link_task_test SOURCES two_link_task_test.cc LIBS dynamem_core)
dynamem_test(classic_control_test SOURCES classic_control_test.cc LIBS dynamem_core)
