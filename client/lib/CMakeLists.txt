# dynamem_durable_file: a file written whole or not at all (durable_file.h); the client's backups
# and the daemon's replica record (server/service/replica_record.h) write through it.
add_library(dynamem_durable_file STATIC durable_file.cc)
target_link_libraries(dynamem_durable_file PUBLIC absl::status absl::statusor absl::strings)

# dynamem_client: the C++ client library of dynamemd (Client, ControlLoop, IngestStream, the
# export file format) over the generated stubs. No dependency on core/.
add_library(dynamem_client STATIC
  client.cc
  control_loop.cc
  grpc_status.cc
  ingest_stream.cc
  request_check.cc
  session_file.cc)
target_link_libraries(dynamem_client PUBLIC dynamem_proto dynamem_wire dynamem_durable_file
  absl::status absl::statusor absl::time
  absl::strings absl::span)
# XXH3 (Debian's libxxhash-dev): the export file's trailer (session_file.h) and the checksum of a
# backup stream (proto/dynamem/v1/backup_checksum.h).
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
target_link_libraries(dynamem_client PRIVATE PkgConfig::XXHASH)
