# core/: everything below the RPC edge. No target here links gRPC; only
# core/model and core/train include libtorch headers (see docs/architecture.md).

# persona_util: logging, status helpers, process facts.
configure_file(util/version.cc.in ${CMAKE_CURRENT_BINARY_DIR}/util/version.cc @ONLY)
add_library(persona_util STATIC
  ${CMAKE_CURRENT_BINARY_DIR}/util/version.cc
  util/blas_info.cc
  util/log.cc
  util/signals.cc
  util/tcp_listener.cc)
persona_target_defaults(persona_util)
target_link_libraries(persona_util PUBLIC
  absl::status absl::statusor absl::strings absl::time absl::synchronization
  ${CMAKE_DL_LIBS})
add_library(persona::util ALIAS persona_util)

# persona_command_line: every executable's flag parsing and --help.
add_library(persona_command_line STATIC util/command_line.cc)
persona_target_defaults(persona_command_line)
target_link_libraries(persona_command_line PUBLIC absl::strings absl::flags_usage PRIVATE absl::flags_parse)
add_library(persona::command_line ALIAS persona_command_line)

# persona_model_api: torch-free model surface (config, checkpoint format,
# the GestureModel interface the engine programs against).
add_library(persona_model_api STATIC
  model/gesture_model.cc
  model/model_config.cc
  model/safetensors.cc)
persona_target_defaults(persona_model_api)
target_link_libraries(persona_model_api PUBLIC persona_util persona_motion
  nlohmann_json::nlohmann_json absl::span)
add_library(persona::model_api ALIAS persona_model_api)

# persona_model: the PersonaGest networks in libtorch. With persona_train the
# only libraries whose sources include libtorch headers; their headers under
# model/nn/ and model/{generation,checkpoint}.h are for core/model and
# core/train only.
add_library(persona_model STATIC
  model/checkpoint.cc
  model/counter_noise.cc
  model/generation.cc
  model/nn/generators.cc
  model/nn/grouped.cc
  model/nn/layers.cc
  model/nn/persona_net.cc
  model/nn/rvq_vae.cc
  model/nn/speech_face.cc
  model/nn/whisper_encoder.cc
  model/torch_gesture_model.cc
  model/torch_runtime.cc)
persona_target_defaults(persona_model)
# The BLAS libtorch uses (libblas.so.3, resolved by the alternatives system),
# called directly for batched small matrix products (nn/layers.cc).
find_library(PERSONA_BLAS_LIBRARY blas REQUIRED)
target_link_libraries(persona_model PUBLIC persona_model_api persona_audio ${TORCH_LIBRARIES}
  PRIVATE ${PERSONA_BLAS_LIBRARY} OpenMP::OpenMP_CXX)
add_library(persona::model ALIAS persona_model)

# ---- Motion, audio and dataset layer (docs/data.md). No torch, no gRPC.
if(PERSONA_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "PERSONA_BUILD_FUZZERS needs clang (scripts/fuzz.sh sets CC=clang CXX=clang++)")
  endif()
  # Coverage instrumentation for libFuzzer in the libraries the fuzz targets
  # link; the targets themselves add -fsanitize=fuzzer (tests/fuzz/).
  set(PERSONA_FUZZ_INSTRUMENT -fsanitize=fuzzer-no-link)
endif()

# persona_npy: .npy/.npz files and whole-file I/O.
add_library(persona_npy STATIC
  util/file_io.cc
  util/npy.cc)
persona_target_defaults(persona_npy)
target_compile_options(persona_npy PRIVATE ${PERSONA_FUZZ_INSTRUMENT})
target_link_libraries(persona_npy PUBLIC persona_util absl::span PRIVATE PkgConfig::LIBZIP ZLIB::ZLIB)
add_library(persona::npy ALIAS persona_npy)

# persona_motion: SMPL-X layout, rotations, BEAT2 npz, body-part features,
# normalisation and forward kinematics.
add_library(persona_motion STATIC
  motion/body_parts.cc
  motion/bvh_export.cc
  motion/gltf_export.cc
  motion/motion_clip.cc
  motion/normalizer.cc
  motion/rotation.cc
  motion/skeleton.cc)
persona_target_defaults(persona_motion)
target_compile_options(persona_motion PRIVATE ${PERSONA_FUZZ_INSTRUMENT})
target_link_libraries(persona_motion PUBLIC persona_npy persona_util absl::span
  PRIVATE nlohmann_json::nlohmann_json absl::str_format)
add_library(persona::motion ALIAS persona_motion)

# persona_audio: audio files, resampling, PCM streams and the feature front end.
add_library(persona_audio STATIC
  audio/audio_file.cc
  audio/features.cc
  audio/pcm_decoder.cc
  audio/resampler.cc)
persona_target_defaults(persona_audio)
target_compile_options(persona_audio PRIVATE ${PERSONA_FUZZ_INSTRUMENT})
target_link_libraries(persona_audio
  PUBLIC persona_util absl::span absl::synchronization
  PRIVATE persona_npy PkgConfig::SNDFILE PkgConfig::SAMPLERATE PkgConfig::FFTW3F)
add_library(persona::audio ALIAS persona_audio)

# persona_data: BEAT2 dataset loading (TextGrid, phones, sem, split csv),
# importers of other sources (TalkSHOW npz, BVH mocap retargeted to SMPL-X)
# and the synthetic BEAT2-layout generator for tests.
add_library(persona_data STATIC
  data/beat2_dataset.cc
  data/bvh.cc
  data/phonemes.cc
  data/sem_file.cc
  data/synthetic_dataset.cc
  data/talkshow.cc
  data/textgrid.cc)
persona_target_defaults(persona_data)
target_compile_options(persona_data PRIVATE ${PERSONA_FUZZ_INSTRUMENT})
target_link_libraries(persona_data
  PUBLIC persona_motion persona_audio persona_npy persona_util
  PRIVATE absl::flat_hash_map)
add_library(persona::data ALIAS persona_data)

# persona_engine: the streaming engine (sessions, sliding windows, overlap-
# add, the inference worker). Torch-free and gRPC-free.
add_library(persona_engine STATIC
  engine/admission.cc
  engine/audio_intake.cc
  engine/engine.cc
  engine/frame_assembler.cc
  engine/frame_finaliser.cc
  engine/inference_worker.cc
  engine/offline_stream.cc
  engine/overlap_add.cc
  engine/profile.cc
  engine/session.cc
  engine/session_checkpoint.cc
  engine/session_options.cc
  engine/speech_timeline.cc
  engine/transcript_window.cc
  engine/window_plan.cc
  engine/window_cost.cc
  engine/window_scheduler.cc)
persona_target_defaults(persona_engine)
target_link_libraries(persona_engine PUBLIC persona_model_api persona_audio persona_motion
  absl::synchronization absl::time absl::status absl::statusor absl::hash)
add_library(persona::engine ALIAS persona_engine)

# persona_train: the training pipeline and the evaluation metrics behind
# persona-train and persona-eval (docs/training.md). With persona_model the
# only library whose sources include libtorch; its public headers
# trainer.h, evaluator.h, training_set.h, metrics.h, listening_metrics.h,
# onsets.h, plots.h and
# progress.h are torch-free.
# persona_plots: the PNG plots (cairo) and the training log reader behind
# them, torch-free so persona-client can draw a contact sheet too.
add_library(persona_plots STATIC
  train/plots.cc
  train/progress.cc)
persona_target_defaults(persona_plots)
target_link_libraries(persona_plots PUBLIC persona_motion persona_util
  PRIVATE absl::str_format PkgConfig::CAIRO)
add_library(persona::plots ALIAS persona_plots)

add_library(persona_train STATIC
  train/evaluator.cc
  train/listening_metrics.cc
  train/losses.cc
  train/metrics.cc
  train/onsets.cc
  train/train_checkpoint.cc
  train/trainer.cc
  train/training_set.cc)
persona_target_defaults(persona_train)
target_link_libraries(persona_train
  PUBLIC persona_model persona_data persona_engine persona_motion persona_audio persona_npy persona_util persona_plots
  PRIVATE nlohmann_json::nlohmann_json absl::str_format PkgConfig::FFTW3F)
add_library(persona::train ALIAS persona_train)
