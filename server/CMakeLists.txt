# dynamemd: the gRPC daemon. Each part adds its own targets.
# Held to the warnings of core/ (DYNAMEM_STRICT_WARNINGS, as errors).
add_compile_options(${DYNAMEM_STRICT_WARNINGS})
add_subdirectory(store)
add_subdirectory(ops)

# dynamem_server: sessions (core's model and agents behind the API's options) and the gRPC
# service; dynamemd is its main.
add_library(dynamem_server STATIC
  session/session.cc
  session/session_manager.cc
  service/auth.cc
  service/tls.cc
  service/dynamem_service.cc
  service/session_stream.cc
  service/work_queue.cc
  service/replica_record.cc
  service/rpc_metrics.cc
  service/daemon_metrics.cc)
# libcrypto (Debian's libssl-dev, which gRPC links too): SHA-256 and constant-time compares of
# the tokens (service/auth.cc), and the certificate checks of dynamemd's --tls_* flags.
find_package(OpenSSL REQUIRED)
target_link_libraries(dynamem_server PUBLIC dynamem_core dynamem_proto dynamem_wire dynamem_store
  dynamem_ops OpenSSL::Crypto)
# The replica record's durable write (service/replica_record.h).
target_link_libraries(dynamem_server PRIVATE dynamem_durable_file)
# XXH3 (Debian's libxxhash-dev): the checksum of a backup stream (BackupDatabase).
target_link_libraries(dynamem_server PRIVATE xxhash)

add_executable(dynamemd dynamemd.cc)
target_link_libraries(dynamemd PRIVATE dynamem_server gRPC::grpc++_reflection
  absl::flags absl::flags_parse absl::flags_usage)
