// persona-bench's sessions mode: N concurrent sessions streaming audio at
// real-time pace through the engine (model, batching, windows, overlap-add),
// measuring each frame's audio-to-frame lag; with --sweep, the largest N that
// stays real time.
#ifndef PERSONA_TOOLS_BENCH_SESSIONS_BENCH_H_
#define PERSONA_TOOLS_BENCH_SESSIONS_BENCH_H_

#include <string>

#include "absl/status/status.h"

namespace persona::bench {

struct SessionsBenchOptions {
  int sessions = 1;           // With sweep: the largest N tried.
  bool sweep = false;         // Try 1, 2, 4, ... up to `sessions`.
  std::string profile = "quality";
  std::string model_dir;      // Empty: random weights of `preset`.
  std::string preset = "small";
  std::string audio_path;     // Empty: the bundled sample utterance.
  double seconds = 20;        // Audio per session.
  int chunk_ms = 100;
  int threads = 0;
  int blas_threads = 1;
  std::string precision = "fp32";
  std::string device = "cpu";  // cpu or cuda:N
  int max_batch_size = 16;
  double max_queue_delay_ms = 5;
  bool json = false;
};

absl::Status RunSessionsBench(const SessionsBenchOptions& options);

}  // namespace persona::bench

#endif  // PERSONA_TOOLS_BENCH_SESSIONS_BENCH_H_
