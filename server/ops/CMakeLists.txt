# dynamem_ops: the daemon's event log (spdlog), its Prometheus metrics in the text exposition
# format and their HTTP endpoint (cpp-httplib). No gRPC: the service feeds it.
find_package(spdlog REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(dynamem_ops STATIC log.cc metrics.cc metrics_server.cc)
target_link_libraries(dynamem_ops
  PUBLIC absl::status absl::statusor absl::strings absl::synchronization absl::span absl::time
    absl::flat_hash_map
  PRIVATE spdlog::spdlog nlohmann_json::nlohmann_json PkgConfig::HTTPLIB Threads::Threads)
