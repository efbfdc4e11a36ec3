# Operator tools: persona-train, persona-eval, persona-bench, persona-import.

# The data flags persona-train and persona-eval share.
add_library(persona_tool_data_flags STATIC common/data_flags.cc)
persona_target_defaults(persona_tool_data_flags)
target_link_libraries(persona_tool_data_flags PUBLIC persona::train absl::flags absl::strings absl::status)

add_executable(persona-train train/main.cc)
persona_target_defaults(persona-train)
target_link_libraries(persona-train PRIVATE persona_tool_data_flags persona::train persona::model persona::util
  persona::command_line absl::strings)

add_executable(persona-eval eval/main.cc)
persona_target_defaults(persona-eval)
target_link_libraries(persona-eval PRIVATE persona_tool_data_flags persona::train persona::model persona::util
  persona::command_line absl::strings)

add_executable(persona-import import/main.cc)
persona_target_defaults(persona-import)
target_link_libraries(persona-import PRIVATE persona::data persona::command_line absl::flags absl::strings)

add_executable(persona-bench
  bench/main.cc
  bench/model_bench.cc
  bench/sessions_bench.cc)
persona_target_defaults(persona-bench)
target_compile_definitions(persona-bench PRIVATE PERSONA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(persona-bench PRIVATE persona::util persona::model persona::engine nlohmann_json::nlohmann_json
  persona::command_line absl::str_format)
