# dynamem_core: the pure library (memory, kd-tree, LLR, simulators). It links Eigen, Abseil and the
# system's threads only, never gRPC or Protobuf. Each subfolder adds its own sources.
add_library(dynamem_core STATIC)
target_link_libraries(dynamem_core PUBLIC
  Threads::Threads Eigen3::Eigen Boost::headers
  absl::status absl::statusor absl::strings absl::str_format absl::span absl::inlined_vector
  absl::flat_hash_map absl::random_random)
target_compile_options(dynamem_core PRIVATE ${DYNAMEM_STRICT_WARNINGS})

add_subdirectory(approx)
add_subdirectory(memory)
add_subdirectory(model)
add_subdirectory(rl)
add_subdirectory(sim)
add_subdirectory(util)
