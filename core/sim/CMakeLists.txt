target_sources(dynamem_core PRIVATE
  cart_pole.cc
  mountain_car.cc
  pendulum.cc
  random_input.cc
  test_functions.cc
  two_link_arm.cc
  two_link_task.cc)
