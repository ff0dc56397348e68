set(DYNAMEM_MEMORY_SOURCES
  brute_force.cc
  kd_tree.cc
  kd_tree_builder.cc
  kd_tree_dynamic.cc
  kd_tree_search.cc
  knn_kernel.cc
  memory.cc
  metric.cc
  sample_store.cc
  scan.cc)
target_sources(dynamem_core PRIVATE ${DYNAMEM_MEMORY_SOURCES})
# The searches promise distances bit-identical to BruteForceNearest: no fused multiply-adds.
set_source_files_properties(${DYNAMEM_MEMORY_SOURCES} DIRECTORY ${PROJECT_SOURCE_DIR}/core
  PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
