# Operator tools: persona-train, persona-bench (and persona-eval).
add_executable(persona-train train/main.cc)
persona_target_defaults(persona-train)
target_link_libraries(persona-train PRIVATE persona::util absl::flags_parse absl::flags_usage)

add_executable(persona-bench bench/main.cc)
persona_target_defaults(persona-bench)
target_link_libraries(persona-bench PRIVATE persona::util persona::model
  absl::flags_parse absl::flags_usage)
