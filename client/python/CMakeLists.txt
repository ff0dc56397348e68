# The Python client: the package `dynamem` laid out in build/python/, its sources copied from here
# and its dynamem.v1 stubs generated from proto/ by Debian's protoc and grpc_python_plugin
# (never committed). PYTHONPATH=build/python makes it importable by /usr/bin/python3.
find_program(DYNAMEM_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)

set(PY_OUT ${PROJECT_BINARY_DIR}/python)
set(PY_PROTO_DIR ${PROJECT_SOURCE_DIR}/proto)
set(PY_PROTOS dynamem errors)

set(PY_GENERATED)
set(PY_PROTO_FILES)
foreach(name ${PY_PROTOS})
  list(APPEND PY_GENERATED ${PY_OUT}/dynamem/v1/${name}_pb2.py ${PY_OUT}/dynamem/v1/${name}_pb2_grpc.py)
  list(APPEND PY_PROTO_FILES ${PY_PROTO_DIR}/dynamem/v1/${name}.proto)
endforeach()
add_custom_command(
  OUTPUT ${PY_GENERATED}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PY_OUT}/dynamem/v1
  COMMAND protobuf::protoc -I${PY_PROTO_DIR}
    --python_out=${PY_OUT} --grpc_python_out=${PY_OUT}
    --plugin=protoc-gen-grpc_python=${DYNAMEM_GRPC_PYTHON_PLUGIN}
    ${PY_PROTO_FILES}
  DEPENDS ${PY_PROTO_FILES} protobuf::protoc
  COMMENT "protoc (Python): dynamem/v1/{dynamem,errors}.proto"
  VERBATIM)

file(GLOB_RECURSE PY_SOURCES CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
  ${CMAKE_CURRENT_SOURCE_DIR}/dynamem/*.py)
set(PY_COPIED)
foreach(source ${PY_SOURCES})
  add_custom_command(
    OUTPUT ${PY_OUT}/${source}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/${source} ${PY_OUT}/${source}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${source}
    VERBATIM)
  list(APPEND PY_COPIED ${PY_OUT}/${source})
endforeach()
# The versions Client checks at connect, the same as the C++ library's (dynamem/v1/version.h).
configure_file(_version.py.in ${PY_OUT}/dynamem/_version.py @ONLY)
add_custom_target(dynamem_python ALL DEPENDS ${PY_GENERATED} ${PY_COPIED})
