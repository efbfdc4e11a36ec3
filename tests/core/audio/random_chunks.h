// Random chunkings for the streaming tests: the same data split at random
// places must decode, resample and featurise exactly as in one piece.
#ifndef PERSONA_TESTS_CORE_AUDIO_RANDOM_CHUNKS_H_
#define PERSONA_TESTS_CORE_AUDIO_RANDOM_CHUNKS_H_

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <random>
#include <vector>

namespace persona::audio {

// Chunk sizes in [min_chunk, max_chunk] (the last may be shorter) that add
// up to `total`. Zero-sized chunks are allowed when min_chunk is 0.
inline std::vector<size_t> RandomChunks(size_t total, size_t min_chunk, size_t max_chunk, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<size_t> size(min_chunk, max_chunk);
  std::vector<size_t> chunks;
  for (size_t done = 0; done < total;) {
    const size_t n = std::min(size(rng), total - done);
    chunks.push_back(n);
    done += n;
  }
  return chunks;
}

}  // namespace persona::audio

#endif  // PERSONA_TESTS_CORE_AUDIO_RANDOM_CHUNKS_H_
