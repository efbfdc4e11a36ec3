# core/: everything below the RPC edge. No target here links gRPC; only
# core/model and core/train include libtorch headers (see docs/architecture.md).

# persona_util: logging, status helpers, process facts.
configure_file(util/version.cc.in ${CMAKE_CURRENT_BINARY_DIR}/util/version.cc @ONLY)
add_library(persona_util STATIC
  ${CMAKE_CURRENT_BINARY_DIR}/util/version.cc
  util/blas_info.cc
  util/log.cc
  util/signals.cc)
persona_target_defaults(persona_util)
target_link_libraries(persona_util PUBLIC
  absl::status absl::statusor absl::strings absl::time absl::synchronization
  ${CMAKE_DL_LIBS})
add_library(persona::util ALIAS persona_util)

# persona_model: the PersonaGest networks in libtorch. The only library (with
# persona_train) whose sources include libtorch headers.
add_library(persona_model STATIC
  model/torch_runtime.cc)
persona_target_defaults(persona_model)
target_link_libraries(persona_model PUBLIC persona_util PRIVATE ${TORCH_LIBRARIES})
add_library(persona::model ALIAS persona_model)
