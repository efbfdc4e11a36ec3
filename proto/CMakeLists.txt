# persona_proto: generated Protobuf and gRPC code for the public API, the
# server's internal resume-token state, and the grpc.health.v1 client stub.
# Only server/, client/ and their tests link it; core/ never does.
set(PERSONA_PROTOS
  persona/v1/gesture_service.proto
  persona/internal/resume_state.proto
  grpc/health/v1/health.proto)

set(generated_sources "")
foreach(proto IN LISTS PERSONA_PROTOS)
  get_filename_component(stem "${proto}" NAME_WE)
  get_filename_component(dir "${proto}" DIRECTORY)
  set(out "${PROJECT_BINARY_DIR}/proto/${dir}/${stem}")
  add_custom_command(
    OUTPUT "${out}.pb.cc" "${out}.pb.h" "${out}.grpc.pb.cc" "${out}.grpc.pb.h"
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${PROJECT_BINARY_DIR}/proto
      --grpc_out=${PROJECT_BINARY_DIR}/proto
      --plugin=protoc-gen-grpc=${PERSONA_GRPC_CPP_PLUGIN}
      "${CMAKE_CURRENT_SOURCE_DIR}/${proto}"
    DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${proto}"
    COMMENT "Generating C++ code for ${proto}"
    VERBATIM)
  list(APPEND generated_sources "${out}.pb.cc" "${out}.grpc.pb.cc")
endforeach()

add_library(persona_proto STATIC ${generated_sources})
# Generated code is not ours to keep warning-free.
# Generated files include each other as "persona/v1/...", ours as
# "proto/persona/v1/...".
target_include_directories(persona_proto PUBLIC ${PROJECT_BINARY_DIR} ${PROJECT_BINARY_DIR}/proto)
target_link_libraries(persona_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
add_library(persona::proto ALIAS persona_proto)
