# persona_server_lib: the gRPC service (reactors, status conversion, metrics);
# persona-server: its executable.
add_library(persona_server_lib STATIC
  metrics_http_server.cc
  server_app.cc
  server_flags.cc)
persona_target_defaults(persona_server_lib)
target_link_libraries(persona_server_lib PUBLIC
  persona::proto persona::util persona::model
  gRPC::grpc++ gRPC::grpc++_reflection
  prometheus-cpp::core prometheus-cpp::pull
  absl::flags absl::status absl::statusor)
add_library(persona::server ALIAS persona_server_lib)

add_executable(persona-server main.cc)
persona_target_defaults(persona-server)
target_link_libraries(persona-server PRIVATE persona::server absl::flags_parse absl::flags_usage)
