# Compiler settings shared by every PersonaGest target: ccache, warnings and
# sanitizers. Targets opt in through persona_target_defaults().

find_program(PERSONA_CCACHE ccache)
if(PERSONA_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${PERSONA_CCACHE}")
  set(CMAKE_C_COMPILER_LAUNCHER "${PERSONA_CCACHE}")
endif()

set(PERSONA_WARNING_FLAGS -Wall -Wextra -Wno-unused-parameter)
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  list(APPEND PERSONA_WARNING_FLAGS -Wthread-safety)
endif()
if(PERSONA_WERROR)
  list(APPEND PERSONA_WARNING_FLAGS -Werror)
endif()

set(PERSONA_SANITIZER_FLAGS "")
if(PERSONA_SANITIZE STREQUAL "address")
  set(PERSONA_SANITIZER_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer
                              -fno-sanitize-recover=undefined)
elseif(PERSONA_SANITIZE STREQUAL "thread")
  set(PERSONA_SANITIZER_FLAGS -fsanitize=thread -fno-omit-frame-pointer)
elseif(NOT PERSONA_SANITIZE STREQUAL "")
  message(FATAL_ERROR "PERSONA_SANITIZE must be empty, 'address' or 'thread', got '${PERSONA_SANITIZE}'")
endif()
if(PERSONA_SANITIZER_FLAGS)
  # Sanitizers must see every object and the link, including third-party
  # headers compiled into our objects.
  add_compile_options(${PERSONA_SANITIZER_FLAGS})
  add_link_options(${PERSONA_SANITIZER_FLAGS})
  # GCC's flow analysis sees through the sanitizer instrumentation badly and
  # reports maybe-uninitialized inside libtorch's optional<Generator> (GCC
  # documents such false positives); plain builds keep the warning.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    list(APPEND PERSONA_WARNING_FLAGS -Wno-maybe-uninitialized)
  endif()
endif()

# persona_target_defaults(<target>): warnings (as errors in CI), the LSan
# suppressions in executables of ASan builds, and the repo
# root as include directory, so includes read "core/motion/rotation.h".
function(persona_target_defaults target)
  target_compile_options(${target} PRIVATE ${PERSONA_WARNING_FLAGS})
  get_target_property(type ${target} TYPE)
  if(PERSONA_SANITIZE STREQUAL "address" AND type STREQUAL "EXECUTABLE")
    target_sources(${target} PRIVATE ${PROJECT_SOURCE_DIR}/cmake/lsan_suppressions.cc)
  endif()
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}>)
endfunction()
