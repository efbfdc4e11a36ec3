# persona_client_lib: the client commands; persona-client: its executable.
add_library(persona_client_lib STATIC
  commands.cc)
persona_target_defaults(persona_client_lib)
target_link_libraries(persona_client_lib PUBLIC persona::proto persona::util
  gRPC::grpc++ absl::flags absl::time)
add_library(persona::client ALIAS persona_client_lib)

add_executable(persona-client main.cc)
persona_target_defaults(persona-client)
target_link_libraries(persona-client PRIVATE persona::client absl::flags_parse absl::flags_usage)
