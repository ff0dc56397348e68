# dynamem_proto: the API (dynamem.v1) as generated C++ messages and gRPC stubs. Only server/,
# client/ and their tests link it; core/ never does.
set(PROTO_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
set(GEN_SRCS)
foreach(name dynamem errors)
  set(proto ${PROTO_DIR}/dynamem/v1/${name}.proto)
  set(out ${GEN_DIR}/dynamem/v1/${name}.pb.cc ${GEN_DIR}/dynamem/v1/${name}.pb.h
          ${GEN_DIR}/dynamem/v1/${name}.grpc.pb.cc ${GEN_DIR}/dynamem/v1/${name}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${out}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}
    COMMAND protobuf::protoc
      --cpp_out=${GEN_DIR} --grpc_out=${GEN_DIR}
      --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
      -I${PROTO_DIR} ${proto}
    DEPENDS ${proto} protobuf::protoc gRPC::grpc_cpp_plugin
    COMMENT "protoc: dynamem/v1/${name}.proto"
    VERBATIM)
  list(APPEND GEN_SRCS ${out})
endforeach()

# dynamem/v1/version.h: the project's and the API's versions (GetServerInfo, the clients' check;
# the Python client's dynamem/_version.py has the same). The API's minor version counts the
# wire-compatible additions to dynamem.v1.
set(DYNAMEM_API_MAJOR 1 CACHE INTERNAL "")
set(DYNAMEM_API_MINOR 1 CACHE INTERNAL "")
configure_file(${PROTO_DIR}/dynamem/v1/version.h.in ${GEN_DIR}/dynamem/v1/version.h @ONLY)

add_library(dynamem_proto STATIC ${GEN_SRCS})
# Generated code is not ours to keep warning-free.
target_compile_options(dynamem_proto PRIVATE -w)
target_include_directories(dynamem_proto SYSTEM PUBLIC $<BUILD_INTERFACE:${GEN_DIR}>)
target_link_libraries(dynamem_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

# dynamem_wire: the one translation between the API's messages and the domain types of core/
# and of the daemon, used by server/ and client/. Links core and the generated messages only.
add_library(dynamem_wire STATIC convert/admin.cc convert/chunk_checksum.cc convert/options.cc
  convert/predictions.cc convert/replica.cc convert/session_calls.cc convert/status_details.cc
  convert/transitions.cc)
target_link_libraries(dynamem_wire PUBLIC dynamem_core dynamem_proto absl::status absl::strings
  absl::time absl::flat_hash_set)
# Held to the warnings of core/ (DYNAMEM_STRICT_WARNINGS, as errors); the generated code is not.
target_compile_options(dynamem_wire PRIVATE ${DYNAMEM_STRICT_WARNINGS})
# XXH3 (Debian's libxxhash-dev) for the export chunks' checksums (chunk_checksum.h).
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
# The replica mapping's CRC-32 (proto/convert/replica.h) is zlib's, which gRPC already needs.
find_package(ZLIB REQUIRED)
target_link_libraries(dynamem_wire PRIVATE PkgConfig::XXHASH ZLIB::ZLIB)
