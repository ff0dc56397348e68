target_sources(dynamem_core PRIVATE
  random_input.cc
  test_functions.cc
  two_link_arm.cc)
