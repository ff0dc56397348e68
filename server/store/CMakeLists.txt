# dynamem_store: the daemon's SQLite persistence. Pure C++: SQLite3 and Abseil only, never gRPC
# or Protobuf.
# XXH3 (Debian's libxxhash-dev) checksums every log row (row_checksum.h).
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
add_library(dynamem_store STATIC backup.cc schema.cc sqlite.cc store.cc)
target_link_libraries(dynamem_store
  PUBLIC absl::status absl::statusor absl::strings absl::synchronization absl::time
         absl::function_ref absl::random_random
  PRIVATE SQLite::SQLite3 absl::flat_hash_map Threads::Threads PkgConfig::XXHASH)
