target_sources(dynamem_core PRIVATE
  brute_force.cc
  memory.cc
  metric.cc
  sample_store.cc)
