# The GoogleTest suite. tests/ mirrors the source tree; each directory builds
# one test binary whose tests ctest discovers individually.

add_library(persona_testing STATIC
  testing/fixtures.cc
  testing/http_get.cc
  testing/subprocess.cc)
persona_target_defaults(persona_testing)
target_compile_definitions(persona_testing PRIVATE
  PERSONA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  PERSONA_BINARY_DIR="${PROJECT_BINARY_DIR}/bin")
target_link_libraries(persona_testing PUBLIC GTest::gtest GTest::gmock absl::time absl::strings absl::status
  absl::statusor)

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
  SOURCES core/util/log_test.cc core/util/blas_info_test.cc core/util/command_line_test.cc
  LIBS persona::util persona::command_line)

persona_add_tests(server_tests
  SOURCES server/server_integration_test.cc server/tls_test.cc server/flow_control_test.cc
    server/work_queue_test.cc server/proto_convert_test.cc server/metrics_http_server_test.cc
    server/resume_token_test.cc server/resume_test.cc
  LIBS persona::server persona_random_model persona_fake_model
  LABELS integration)

persona_add_tests(server_binary_tests
  SOURCES server/server_binary_test.cc
  LIBS persona::util persona::audio persona::motion persona_random_model
  LABELS integration)
add_dependencies(server_binary_tests persona-server persona-client)

# persona-client's commands as processes against a persona-server process.
persona_add_tests(client_tests
  SOURCES client/client_test.cc client/preview_server_test.cc
  LIBS persona::client persona::util persona::audio persona::motion persona::data persona_random_model nlohmann_json::nlohmann_json
  LABELS integration)
add_dependencies(client_tests persona-server persona-client)

# ---- Motion, audio and dataset layer (docs/data.md).
persona_add_tests(npy_tests
  SOURCES core/util/npy_test.cc
  LIBS persona::npy)

# Random-weight model directories for tests that need the real model.
add_library(persona_random_model STATIC testing/random_model.cc)
persona_target_defaults(persona_random_model)
target_link_libraries(persona_random_model PUBLIC persona::model)
add_executable(persona_make_random_model testing/make_random_model.cc)
persona_target_defaults(persona_make_random_model)
target_link_libraries(persona_make_random_model PRIVATE persona_random_model)

add_executable(persona_describe_checkpoint testing/describe_checkpoint.cc)
persona_target_defaults(persona_describe_checkpoint)
target_link_libraries(persona_describe_checkpoint PRIVATE persona::model)

# A deterministic GestureModel for engine and server tests (torch-free).
add_library(persona_fake_model STATIC testing/fake_gesture_model.cc)
persona_target_defaults(persona_fake_model)
target_link_libraries(persona_fake_model PUBLIC persona::model_api persona::audio absl::synchronization)

persona_add_tests(model_api_tests
  SOURCES core/model/model_config_test.cc core/model/safetensors_test.cc
  LIBS persona::model_api)

persona_add_tests(model_tests
  SOURCES core/model/counter_noise_test.cc core/model/generation_test.cc core/model/precision_test.cc
    core/model/default_model_test.cc
  LIBS persona::model persona::audio)

persona_add_tests(engine_tests
  SOURCES
    core/engine/admission_test.cc
    core/engine/audio_intake_test.cc
    core/engine/engine_test.cc
    core/engine/frame_finaliser_test.cc
    core/engine/offline_stream_test.cc
    core/engine/profile_test.cc
    core/engine/session_options_test.cc
    core/engine/speech_timeline_test.cc
    core/engine/transcript_window_test.cc
    core/engine/window_cost_test.cc
    core/engine/window_plan_test.cc
    core/engine/window_scheduler_test.cc
  LIBS persona::engine persona_fake_model)

persona_add_tests(motion_tests
  SOURCES
    core/motion/body_parts_test.cc
    core/motion/bvh_export_test.cc
    core/motion/gltf_export_test.cc
    core/motion/motion_clip_test.cc
    core/motion/normalizer_test.cc
    core/motion/rotation_test.cc
    core/motion/skeleton_test.cc
    core/motion/smplx_layout_test.cc
  LIBS persona::motion persona::data nlohmann_json::nlohmann_json)

persona_add_tests(audio_tests
  SOURCES
    core/audio/audio_file_test.cc
    core/audio/features_test.cc
    core/audio/pcm_decoder_test.cc
    core/audio/resampler_test.cc
    core/audio/streaming_pipeline_test.cc
  LIBS persona::audio persona::npy)

persona_add_tests(data_tests
  SOURCES
    core/data/beat2_dataset_test.cc
    core/data/bvh_test.cc
    core/data/phonemes_test.cc
    core/data/sem_file_test.cc
    core/data/synthetic_dataset_test.cc
    core/data/talkshow_test.cc
    core/data/textgrid_test.cc
  LIBS persona::data)

# Feature front-end throughput (Google Benchmark); run by hand, not by ctest:
#   taskset -c 0 build/bin/persona_data_bench --benchmark_repetitions=5
add_executable(persona_data_bench bench/features_benchmark.cc)
persona_target_defaults(persona_data_bench)
target_link_libraries(persona_data_bench PRIVATE persona_testing persona::audio persona::motion persona::data
  benchmark::benchmark)

# Decoding-loop kernels before/after (grouped transformers, direct batched
# products); run by hand or by scripts/bench.sh.
add_executable(persona_model_kernels_bench bench/model_kernels_benchmark.cc)
persona_target_defaults(persona_model_kernels_bench)
target_link_libraries(persona_model_kernels_bench PRIVATE persona::model benchmark::benchmark)

# libFuzzer targets (clang only): scripts/fuzz.sh builds and runs them.
if(PERSONA_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
add_subdirectory(deploy)

# ---- Training and evaluation (docs/training.md).
persona_add_tests(train_tests
  SOURCES
    core/train/evaluator_test.cc
    core/train/listening_metrics_test.cc
    core/train/losses_test.cc
    core/train/metrics_test.cc
    core/train/trainer_test.cc
    core/train/training_set_test.cc
  LIBS persona::train nlohmann_json::nlohmann_json)

# The persona-train / persona-eval / persona-import executables end to end.
persona_add_tests(tools_tests
  SOURCES tools/import_tool_test.cc tools/train_eval_tools_test.cc tools/help_test.cc
  LIBS persona::data persona::util
  LABELS integration)
add_dependencies(tools_tests persona-train persona-eval persona-import persona-bench persona-server persona-client)

add_test(NAME checkpoint_doc_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/docs/checkpoint_doc_test.sh
          $<TARGET_FILE:persona_describe_checkpoint> ${PROJECT_SOURCE_DIR}/docs/checkpoint.md)

# The Python client (clients/python) against a persona-server process, and
# health described through server reflection alone. Debian's interpreter on
# purpose: it has python3-grpcio (scripts/packages/test.txt); exit 77 skips.
add_test(NAME python_client
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/clients/python/test_python_client.py
          --bin-dir ${PROJECT_BINARY_DIR}/bin)
set_tests_properties(python_client PROPERTIES
  LABELS integration TIMEOUT 600 SKIP_RETURN_CODE 77
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1")

# A raw HTTP/2 client that stops reading (python3-h2): the stalled-reader
# cancellation still reaches it as DEADLINE_EXCEEDED. Exit 77 skips.
add_test(NAME raw_http2_stalled_reader
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/raw_http2_test.py --bin-dir ${PROJECT_BINARY_DIR}/bin)
set_tests_properties(raw_http2_stalled_reader PROPERTIES
  LABELS integration TIMEOUT 300 SKIP_RETURN_CODE 77
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1")

# scripts/soak.py in small: 2 real-time streams for 70 s beside vanishing,
# frozen, fast and 1-byte clients lose no frame and fail no client (its
# 10-minute run is a benchmark: docs/performance.md, "Soak").
add_test(NAME soak_smoke
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/soak.py --bin-dir ${PROJECT_BINARY_DIR}/bin
    --sessions 2 --minutes 1.2 --fault_period 20 --out ${PROJECT_BINARY_DIR}/test_tmp/soak_smoke)
set_tests_properties(soak_smoke PROPERTIES
  LABELS integration TIMEOUT 400 ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1")

# The browser preview in Debian's headless Chromium, driven by playwright-core
# (web/node_modules): from files and live (tests/client/preview_browser_test.mjs).
# Exit 77 skips where chromium or the npm packages are missing; CI has both.
find_program(PERSONA_NODE node)
if(PERSONA_NODE)
  add_test(NAME preview_browser
    COMMAND ${PERSONA_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/client/preview_browser_test.mjs
            --bin-dir=${PROJECT_BINARY_DIR}/bin)
  set_tests_properties(preview_browser PROPERTIES
    LABELS integration TIMEOUT 600 SKIP_RETURN_CODE 77 ENVIRONMENT "TEST_TMPDIR=${PROJECT_BINARY_DIR}/test_tmp")
endif()
