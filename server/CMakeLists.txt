# persona_server_lib: the gRPC service (reactors, conversions, metrics,
# resume tokens, the server composition); persona-server: its executable.
# OpenSSL's HMAC-SHA256 signs the resume tokens.
find_package(OpenSSL REQUIRED)
set(PERSONA_DEFAULT_MODEL_DIR "${PROJECT_SOURCE_DIR}/models/default")
set(embedded_sources embedded_model.cc)
if(EXISTS "${PERSONA_DEFAULT_MODEL_DIR}/model.safetensors" AND EXISTS "${PERSONA_DEFAULT_MODEL_DIR}/config.json")
  enable_language(ASM)
  configure_file(embedded_model.S.in "${CMAKE_CURRENT_BINARY_DIR}/embedded_model.S" @ONLY)
  set_source_files_properties("${CMAKE_CURRENT_BINARY_DIR}/embedded_model.S" PROPERTIES
    OBJECT_DEPENDS "${PERSONA_DEFAULT_MODEL_DIR}/model.safetensors;${PERSONA_DEFAULT_MODEL_DIR}/config.json")
  list(APPEND embedded_sources "${CMAKE_CURRENT_BINARY_DIR}/embedded_model.S")
  set(PERSONA_EMBEDS_MODEL ON)
  message(STATUS "persona-server embeds the default model from ${PERSONA_DEFAULT_MODEL_DIR}")
else()
  message(STATUS "No models/default/: persona-server will need --model=DIR")
endif()

add_library(persona_server_lib STATIC
  ${embedded_sources}
  generate.cc
  gesture_service.cc
  metrics.cc
  metrics_http_server.cc
  proto_convert.cc
  resume_token.cc
  server_app.cc
  server_flags.cc
  status_conversion.cc
  stream_gestures.cc)
persona_target_defaults(persona_server_lib)
if(PERSONA_EMBEDS_MODEL)
  target_compile_definitions(persona_server_lib PRIVATE PERSONA_HAS_EMBEDDED_MODEL)
endif()
target_link_libraries(persona_server_lib PUBLIC
  persona::proto persona::engine persona::model persona::data persona::util
  gRPC::grpc++ gRPC::grpc++_reflection
  prometheus-cpp::core OpenSSL::Crypto
  absl::flags absl::random_random absl::str_format absl::status absl::statusor)
add_library(persona::server ALIAS persona_server_lib)

add_executable(persona-server main.cc)
persona_target_defaults(persona-server)
target_link_libraries(persona-server PRIVATE persona::server persona::command_line)
