# dynamem_store: the daemon's SQLite persistence. Pure C++: SQLite3 and Abseil only, never gRPC
# or Protobuf.
# XXH3 (Debian's libxxhash-dev) checksums every row (row_checksum.h, record_checksum.h) and the
# marks file (log_marks.h).
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
add_library(dynamem_store STATIC backup.cc log_marks.cc schema.cc sqlite.cc store.cc)
target_link_libraries(dynamem_store
  PUBLIC absl::status absl::statusor absl::strings absl::synchronization absl::time
         absl::function_ref absl::random_random absl::btree
  PRIVATE SQLite::SQLite3 absl::flat_hash_map Threads::Threads PkgConfig::XXHASH)
