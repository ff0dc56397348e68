# dynamem_client: the C++ client library of dynamemd (Client, ControlLoop, IngestStream, the
# export file format) over the generated stubs. No dependency on core/.
add_library(dynamem_client STATIC
  client.cc
  control_loop.cc
  durable_file.cc
  grpc_status.cc
  ingest_stream.cc
  request_check.cc
  session_file.cc)
target_link_libraries(dynamem_client PUBLIC dynamem_proto dynamem_wire absl::status absl::statusor absl::time
  absl::strings absl::span)
# XXH3 (Debian's libxxhash-dev): the export file's trailer (session_file.h) and the checksum of a
# backup stream (proto/dynamem/v1/backup_checksum.h).
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
target_link_libraries(dynamem_client PRIVATE PkgConfig::XXHASH)
