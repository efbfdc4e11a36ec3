# The Python client: gRPC stubs generated from proto/ at build time, and a
# copy of the persona_client package beside them, in build/python (put it on
# PYTHONPATH). Needs Python's grpcio and protobuf only to run, not to build.
find_program(PERSONA_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)

set(python_out ${PROJECT_BINARY_DIR}/python)
set(proto_dir ${PROJECT_SOURCE_DIR}/proto)
set(stubs
  ${python_out}/persona/v1/gesture_service_pb2.py
  ${python_out}/persona/v1/gesture_service_pb2_grpc.py)
add_custom_command(
  OUTPUT ${stubs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${python_out}
  COMMAND protobuf::protoc
    --proto_path=${proto_dir}
    --python_out=${python_out}
    --grpc_python_out=${python_out}
    --plugin=protoc-gen-grpc_python=${PERSONA_GRPC_PYTHON_PLUGIN}
    ${proto_dir}/persona/v1/gesture_service.proto
  DEPENDS ${proto_dir}/persona/v1/gesture_service.proto
  COMMENT "Generating Python code for persona/v1/gesture_service.proto"
  VERBATIM)

set(package_sources persona_client/__init__.py persona_client/client.py)
set(package_copies "")
foreach(source IN LISTS package_sources)
  add_custom_command(
    OUTPUT ${python_out}/${source}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/${source} ${python_out}/${source}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${source}
    VERBATIM)
  list(APPEND package_copies ${python_out}/${source})
endforeach()

add_custom_target(persona_python_client ALL DEPENDS ${stubs} ${package_copies})
