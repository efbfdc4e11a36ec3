# Operator tools: persona-train, persona-bench (and persona-eval).
add_executable(persona-train train/main.cc)
persona_target_defaults(persona-train)
target_link_libraries(persona-train PRIVATE persona::train persona::model persona::util
  absl::flags_parse absl::flags_usage absl::strings)

add_executable(persona-bench
  bench/main.cc
  bench/model_bench.cc)
persona_target_defaults(persona-bench)
target_link_libraries(persona-bench PRIVATE persona::util persona::model nlohmann_json::nlohmann_json
  absl::flags_parse absl::flags_usage absl::str_format)
