# persona_client_lib: the client commands; persona-client: its executable.
# OpenSSL's SHA-1 for the live preview's WebSocket handshake.
find_package(OpenSSL REQUIRED)
set(preview_sources preview_assets.cc)
if(PERSONA_HAS_WEB_PREVIEW)
  enable_language(ASM)
  configure_file(preview_assets.S.in "${CMAKE_CURRENT_BINARY_DIR}/preview_assets.S" @ONLY)
  set_source_files_properties("${CMAKE_CURRENT_BINARY_DIR}/preview_assets.S" PROPERTIES
    OBJECT_DEPENDS "${PERSONA_WEB_PREVIEW_BUNDLE};${PERSONA_WEB_PREVIEW_PAGE}")
  list(APPEND preview_sources "${CMAKE_CURRENT_BINARY_DIR}/preview_assets.S")
endif()
add_library(persona_client_lib STATIC
  ${preview_sources}
  client_common.cc
  commands.cc
  generate_command.cc
  motion_files.cc
  motion_output.cc
  preview.cc
  preview_command.cc
  preview_server.cc
  stream_command.cc)
persona_target_defaults(persona_client_lib)
if(PERSONA_HAS_WEB_PREVIEW)
  add_dependencies(persona_client_lib persona_web_preview)
  target_compile_definitions(persona_client_lib PRIVATE PERSONA_HAS_WEB_PREVIEW)
endif()
target_link_libraries(persona_client_lib PUBLIC persona::proto persona::util persona::audio persona::motion persona::data persona::plots
  gRPC::grpc++ nlohmann_json::nlohmann_json absl::flags absl::time absl::synchronization OpenSSL::Crypto)
add_library(persona::client ALIAS persona_client_lib)

add_executable(persona-client main.cc)
persona_target_defaults(persona-client)
target_link_libraries(persona-client PRIVATE persona::client persona::command_line)
