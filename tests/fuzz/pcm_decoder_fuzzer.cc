// Fuzzes the streaming PCM decoder with arbitrary chunkings, and the
// feature extractor on what it decodes. The first two bytes choose the
// encoding, channel count and chunk size; the rest is the stream.
// Invariants: chunking never changes the decoded samples, and the features
// of a finished stream have NumMotionFrames(samples) frames.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/audio/features.h"
#include "core/audio/pcm_decoder.h"
#include "tests/fuzz/fuzz_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace persona::audio;
  if (size < 2) return 0;
  const PcmEncoding encoding = (data[0] & 1) ? PcmEncoding::kF32le : PcmEncoding::kS16le;
  const int channels = 1 + ((data[0] >> 1) & 3);
  const size_t chunk = 1 + data[1];
  const absl::string_view stream(reinterpret_cast<const char*>(data + 2), size - 2);

  PcmDecoder whole(encoding, channels);
  std::vector<float> expected;
  const bool whole_ok = whole.Decode(stream, &expected).ok();

  PcmDecoder chunked(encoding, channels);
  std::vector<float> samples;
  bool chunked_ok = true;
  for (size_t i = 0; i < stream.size() && chunked_ok; i += chunk) {
    chunked_ok = chunked.Decode(stream.substr(i, chunk), &samples).ok();
  }
  PERSONA_FUZZ_CHECK(whole_ok == chunked_ok);
  if (!whole_ok) return 0;
  PERSONA_FUZZ_CHECK(samples == expected);
  const size_t frame_bytes = static_cast<size_t>(chunked.bytes_per_frame());
  PERSONA_FUZZ_CHECK(samples.size() == stream.size() / frame_bytes);
  PERSONA_FUZZ_CHECK(chunked.bytes_pending() == static_cast<int64_t>(stream.size() % frame_bytes));
  PERSONA_FUZZ_CHECK(chunked.Finish().ok() == (stream.size() % frame_bytes == 0));

  // Features need audio-range samples (the server clamps nothing, but a
  // decoded s16 stream is always in [-1, 1]; f32 may hold anything finite).
  for (float& x : samples) x = std::clamp(x, -1.0f, 1.0f);
  StreamingFeatureExtractor extractor;
  for (size_t i = 0; i < samples.size(); i += chunk) {
    extractor.Push(absl::MakeConstSpan(samples).subspan(i, std::min(chunk, samples.size() - i)));
  }
  extractor.Finish();
  PERSONA_FUZZ_CHECK(extractor.num_frames_ready() == NumMotionFrames(static_cast<int64_t>(samples.size())));
  for (float v : extractor.frame_features()) PERSONA_FUZZ_CHECK(std::isfinite(v));
  return 0;
}
