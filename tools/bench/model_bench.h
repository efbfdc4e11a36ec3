// persona-bench's model mode: generate windows with random weights and
// report compute per second of motion, per component.
#ifndef PERSONA_TOOLS_BENCH_MODEL_BENCH_H_
#define PERSONA_TOOLS_BENCH_MODEL_BENCH_H_

#include <string>

#include "absl/status/status.h"

namespace persona::bench {

struct ModelBenchOptions {
  std::string preset = "small";
  std::string device = "cpu";
  std::string precision = "fp32";
  std::string speech_encoder;  // Empty: the preset's.
  int threads = 0;
  int blas_threads = -1;  // -1: same as threads.
  int batch = 1;
  int windows = 5;
  int steps = 0;           // 0: the config's (18).
  int locked_tokens = 0;   // 0: a first window (all 32 tokens decoded).
  int hop_frames = 96;     // For the streaming figure.
  bool json = false;
  std::string trace_path;  // Chrome trace of the measured calls (libtorch profiler).
};

absl::Status RunModelBench(const ModelBenchOptions& options);

}  // namespace persona::bench

#endif  // PERSONA_TOOLS_BENCH_MODEL_BENCH_H_
