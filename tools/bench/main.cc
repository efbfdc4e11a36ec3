// persona-bench: throughput and latency benchmarks (docs/performance.md).
//
//   persona-bench [--config=small|paper] [--batch=B] [--threads=T] [--json]
//       generates windows with random weights; reports compute per second of
//       motion for the whole model and per component.
//   persona-bench --sessions=N [--profile=quality|low_latency|live] [--model=DIR]
//       runs N concurrent real-time-paced sessions through the engine.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/flags/flag.h"
#include "core/util/blas_info.h"
#include "core/util/command_line.h"
#include "tools/bench/model_bench.h"
#include "tools/bench/sessions_bench.h"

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
ABSL_FLAG(std::string, trace, "", "Model benchmark: write a Chrome trace of the measured calls");
ABSL_FLAG(int, sessions, 0, "Run N concurrent real-time-paced sessions through the engine");
ABSL_FLAG(int, chunk_ms, 100, "Sessions benchmark: audio per push, in milliseconds");
ABSL_FLAG(bool, sweep, false, "With --sessions: try 1, 2, 4, ... up to N and report the largest real-time N");
ABSL_FLAG(std::string, profile, "quality", "Sessions benchmark profile: quality, low_latency or live");
ABSL_FLAG(std::string, model, "", "Sessions benchmark model directory (empty: random weights of --config)");
ABSL_FLAG(std::string, audio, "", "Sessions benchmark audio (empty: models/samples/sample_utterance.flac)");
ABSL_FLAG(double, seconds, 20, "Audio per session in the sessions benchmark");
ABSL_FLAG(int, max_batch_size, 16, "Sessions benchmark: windows per model call");
ABSL_FLAG(double, max_queue_delay_ms, 5, "Sessions benchmark: batching delay");

int main(int argc, char** argv) {
  persona::ParseProjectCommandLine(argc, argv, "persona-bench [--config=small|paper] [--sessions=N] [--json]");
  const persona::BlasInfo blas = persona::DetectBlas();
  if (!blas.optimized) {
    std::fprintf(stderr, "warning: BLAS is %s (%s); figures will be far below production\n",
                 blas.vendor.c_str(), blas.library_path.c_str());
  }
  if (absl::GetFlag(FLAGS_sessions) > 0) {
    persona::bench::SessionsBenchOptions sessions;
    sessions.sessions = absl::GetFlag(FLAGS_sessions);
    sessions.sweep = absl::GetFlag(FLAGS_sweep);
    sessions.chunk_ms = absl::GetFlag(FLAGS_chunk_ms);
    sessions.profile = absl::GetFlag(FLAGS_profile);
    sessions.model_dir = absl::GetFlag(FLAGS_model);
    sessions.preset = absl::GetFlag(FLAGS_config);
    sessions.audio_path = absl::GetFlag(FLAGS_audio);
    sessions.seconds = absl::GetFlag(FLAGS_seconds);
    sessions.threads = absl::GetFlag(FLAGS_threads);
    sessions.blas_threads = absl::GetFlag(FLAGS_blas_threads) < 0 ? 1 : absl::GetFlag(FLAGS_blas_threads);
    sessions.precision = absl::GetFlag(FLAGS_precision);
    sessions.device = absl::GetFlag(FLAGS_device);
    sessions.max_batch_size = absl::GetFlag(FLAGS_max_batch_size);
    sessions.max_queue_delay_ms = absl::GetFlag(FLAGS_max_queue_delay_ms);
    sessions.json = absl::GetFlag(FLAGS_json);
    const absl::Status status = persona::bench::RunSessionsBench(sessions);
    if (!status.ok()) {
      std::fprintf(stderr, "persona-bench: %s\n", status.ToString().c_str());
      return EXIT_FAILURE;
    }
    return EXIT_SUCCESS;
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
  options.trace_path = absl::GetFlag(FLAGS_trace);
  const absl::Status status = persona::bench::RunModelBench(options);
  if (!status.ok()) {
    std::fprintf(stderr, "persona-bench: %s\n", status.ToString().c_str());
    return EXIT_FAILURE;
  }
  return EXIT_SUCCESS;
}
