# dynamem_proto: the API (dynamem.v1) as generated C++ messages and gRPC stubs. Only server/,
# client/ and their tests link it; core/ never does.
set(DYNAMEM_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/dynamem/v1/dynamem.proto)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(GEN_SRCS
  ${GEN_DIR}/dynamem/v1/dynamem.pb.cc
  ${GEN_DIR}/dynamem/v1/dynamem.pb.h
  ${GEN_DIR}/dynamem/v1/dynamem.grpc.pb.cc
  ${GEN_DIR}/dynamem/v1/dynamem.grpc.pb.h)
get_target_property(GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
add_custom_command(
  OUTPUT ${GEN_SRCS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN_DIR}
  COMMAND protobuf::protoc
    --cpp_out=${GEN_DIR} --grpc_out=${GEN_DIR}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    -I${CMAKE_CURRENT_SOURCE_DIR} ${DYNAMEM_PROTO}
  DEPENDS ${DYNAMEM_PROTO} protobuf::protoc gRPC::grpc_cpp_plugin
  COMMENT "protoc: dynamem/v1/dynamem.proto"
  VERBATIM)

add_library(dynamem_proto STATIC ${GEN_SRCS})
# Generated code is not ours to keep warning-free.
target_compile_options(dynamem_proto PRIVATE -w)
target_include_directories(dynamem_proto SYSTEM PUBLIC ${GEN_DIR})
target_link_libraries(dynamem_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
