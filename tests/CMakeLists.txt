# The GoogleTest suite. tests/ mirrors the source tree; each directory builds
# one test binary whose tests ctest discovers individually.

add_library(persona_testing STATIC
  testing/fixtures.cc
  testing/subprocess.cc)
persona_target_defaults(persona_testing)
target_compile_definitions(persona_testing PRIVATE
  PERSONA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  PERSONA_BINARY_DIR="${PROJECT_BINARY_DIR}/bin")
target_link_libraries(persona_testing PUBLIC GTest::gtest GTest::gmock absl::time absl::strings)

# persona_add_tests(<name> SOURCES ... LIBS ... [LABELS ...])
function(persona_add_tests name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  persona_target_defaults(${name})
  target_link_libraries(${name} PRIVATE persona_testing ${ARG_LIBS} GTest::gmock_main)
  set(properties ENVIRONMENT "TEST_TMPDIR=${PROJECT_BINARY_DIR}/test_tmp")
  if(ARG_LABELS)
    list(APPEND properties LABELS "${ARG_LABELS}")
  endif()
  gtest_discover_tests(${name}
    WORKING_DIRECTORY ${PROJECT_BINARY_DIR}
    PROPERTIES ${properties}
    DISCOVERY_TIMEOUT 60)
endfunction()

file(MAKE_DIRECTORY ${PROJECT_BINARY_DIR}/test_tmp)

persona_add_tests(util_tests
  SOURCES core/util/log_test.cc core/util/blas_info_test.cc
  LIBS persona::util)

persona_add_tests(server_binary_tests
  SOURCES server/server_binary_test.cc
  LIBS persona::util
  LABELS integration)
add_dependencies(server_binary_tests persona-server persona-client)
