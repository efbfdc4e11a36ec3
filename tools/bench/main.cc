// persona-bench: throughput and latency benchmarks (docs/performance.md).
//
//   persona-bench [--config=small|paper] [--batch=B] [--threads=T] [--json]
//       generates windows with random weights; reports compute per second of
//       motion for the whole model and per component.
//   persona-bench --sessions=N [--profile=quality|low_latency] [--model=DIR]
//       runs N concurrent real-time-paced sessions through the engine.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "core/util/blas_info.h"
#include "tools/bench/model_bench.h"

ABSL_FLAG(std::string, config, "small", "Model preset for the model benchmark: small or paper");
ABSL_FLAG(std::string, device, "cpu", "cpu or cuda:N");
ABSL_FLAG(std::string, precision, "fp32", "fp32 or bf16");
ABSL_FLAG(std::string, speech_encoder, "", "Override the preset's speech encoder: default or whisper_base");
ABSL_FLAG(int, threads, 0, "libtorch intra-op threads (0 = all cores)");
ABSL_FLAG(int, blas_threads, -1, "BLAS pool threads (-1 = --threads)");
ABSL_FLAG(int, batch, 1, "Windows per model call");
ABSL_FLAG(int, windows, 5, "Measured model calls (after one warm-up)");
ABSL_FLAG(int, steps, 0, "Decoding steps (0 = the config's 18)");
ABSL_FLAG(int, locked_tokens, 0, "Locked prefix tokens per window (0 = first window)");
ABSL_FLAG(bool, json, false, "Print the figures as one JSON object on the last line");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("persona-bench [--config=small|paper] [--sessions=N] [--json]");
  absl::ParseCommandLine(argc, argv);
  const persona::BlasInfo blas = persona::DetectBlas();
  if (!blas.optimized) {
    std::fprintf(stderr, "warning: BLAS is %s (%s); figures will be far below production\n",
                 blas.vendor.c_str(), blas.library_path.c_str());
  }
  persona::bench::ModelBenchOptions options;
  options.preset = absl::GetFlag(FLAGS_config);
  options.device = absl::GetFlag(FLAGS_device);
  options.precision = absl::GetFlag(FLAGS_precision);
  options.speech_encoder = absl::GetFlag(FLAGS_speech_encoder);
  options.threads = absl::GetFlag(FLAGS_threads);
  options.blas_threads = absl::GetFlag(FLAGS_blas_threads);
  options.batch = absl::GetFlag(FLAGS_batch);
  options.windows = absl::GetFlag(FLAGS_windows);
  options.steps = absl::GetFlag(FLAGS_steps);
  options.locked_tokens = absl::GetFlag(FLAGS_locked_tokens);
  options.json = absl::GetFlag(FLAGS_json);
  const absl::Status status = persona::bench::RunModelBench(options);
  if (!status.ok()) {
    std::fprintf(stderr, "persona-bench: %s\n", status.ToString().c_str());
    return EXIT_FAILURE;
  }
  return EXIT_SUCCESS;
}
