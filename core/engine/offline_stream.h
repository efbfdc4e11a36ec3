// RunOfflineStreams: whole signals through sessions of an Engine, exactly
// as a client streaming them would receive the frames (same windows, locked
// prefixes, overlap-add and post-processing), for evaluation and tools.
// The streams run concurrently, so the worker batches their windows.
//
// Thread-safe (it only uses the Engine's thread-safe API); blocks the
// calling thread until every stream has finished.
#ifndef PERSONA_CORE_ENGINE_OFFLINE_STREAM_H_
#define PERSONA_CORE_ENGINE_OFFLINE_STREAM_H_

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/engine.h"

namespace persona::engine {

// One stream. A value type.
struct OfflineStream {
  std::vector<float> samples_16k;  // Mono, 16 kHz.
  std::vector<WordTiming> words;   // Optional transcript.
  int speaker_index = 0;
  std::vector<model::StyleReference> style_references;
  StreamProfile profile;
  uint64_t seed = 0;
};

// The frames of each stream, in input order. The first failing stream's
// error is returned (the others still run to their end).
absl::StatusOr<std::vector<std::vector<OutputFrame>>> RunOfflineStreams(Engine& engine,
                                                                        const std::vector<OfflineStream>& streams);

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_OFFLINE_STREAM_H_
