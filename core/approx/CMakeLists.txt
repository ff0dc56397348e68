target_sources(dynamem_core PRIVATE
  linear_q_function.cc
  tile_coder.cc)
