# libFuzzer targets for the parsers that read untrusted bytes. Built with
# clang only (PERSONA_BUILD_FUZZERS=ON, see scripts/fuzz.sh); they link the
# data-layer libraries and nothing from libtorch or gRPC.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PERSONA_BUILD_FUZZERS needs clang")
endif()

set(PERSONA_FUZZ_TARGETS)
function(persona_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cc)
  persona_target_defaults(${name})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  set(PERSONA_FUZZ_TARGETS ${PERSONA_FUZZ_TARGETS} ${name} PARENT_SCOPE)
endfunction()

persona_add_fuzzer(npz_fuzzer LIBS persona::npy)
persona_add_fuzzer(beat2_npz_fuzzer LIBS persona::motion)
persona_add_fuzzer(talkshow_npz_fuzzer LIBS persona::data)
persona_add_fuzzer(bvh_fuzzer LIBS persona::data)
persona_add_fuzzer(textgrid_fuzzer LIBS persona::data)
persona_add_fuzzer(sem_file_fuzzer LIBS persona::data)
persona_add_fuzzer(pcm_decoder_fuzzer LIBS persona::audio)

# Writes the seed corpus (valid files of each format) into a directory.
add_executable(persona_fuzz_seeds make_seed_corpus.cc)
persona_target_defaults(persona_fuzz_seeds)
target_link_libraries(persona_fuzz_seeds PRIVATE persona::data)

add_custom_target(persona_fuzzers DEPENDS ${PERSONA_FUZZ_TARGETS} persona_fuzz_seeds)
