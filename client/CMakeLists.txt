# persona_client_lib: the client commands; persona-client: its executable.
add_library(persona_client_lib STATIC
  client_common.cc
  commands.cc
  generate_command.cc
  motion_files.cc
  motion_output.cc
  stream_command.cc)
persona_target_defaults(persona_client_lib)
target_link_libraries(persona_client_lib PUBLIC persona::proto persona::util persona::audio persona::motion persona::data
  gRPC::grpc++ nlohmann_json::nlohmann_json absl::flags absl::time absl::synchronization)
add_library(persona::client ALIAS persona_client_lib)

add_executable(persona-client main.cc)
persona_target_defaults(persona-client)
target_link_libraries(persona-client PRIVATE persona::client persona::command_line)
