// Incremental decoding of raw little-endian PCM (what a streaming client
// sends) into mono float samples, for chunks of any size: bytes of a
// partial sample or frame are kept for the next call.
#ifndef PERSONA_CORE_AUDIO_PCM_DECODER_H_
#define PERSONA_CORE_AUDIO_PCM_DECODER_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace persona::audio {

enum class PcmEncoding { kS16le, kF32le };

// "s16le", "f32le".
const char* PcmEncodingName(PcmEncoding encoding);

// Decodes one PCM stream; multi-channel input is downmixed by the channel
// mean (as Downmix() does for files). s16 samples are scaled by 1/32768,
// matching libsndfile, so a stream and the same data read from a WAV file
// decode to identical floats. Not thread-safe: one per stream.
class PcmDecoder {
 public:
  // `num_channels` must be in [1, 64], else every Decode() fails.
  // `name` prefixes error messages (a stream or file name).
  PcmDecoder(PcmEncoding encoding, int num_channels, std::string name = "pcm");

  // Appends the mono samples of the complete frames in the bytes received
  // so far to `mono_out`. INVALID_ARGUMENT for NaN/Inf f32 samples or a bad
  // channel count; on error neither the decoder nor `mono_out` changes.
  absl::Status Decode(absl::string_view bytes, std::vector<float>* mono_out);
  // Ends the stream. INVALID_ARGUMENT if a partial frame remains (e.g. an odd
  // byte count for mono s16). Resets the decoder for a new stream.
  absl::Status Finish();

  // Bytes of an incomplete frame held for the next Decode().
  int64_t bytes_pending() const { return static_cast<int64_t>(pending_.size()); }
  // Complete frames decoded so far.
  int64_t frames_decoded() const { return frames_decoded_; }
  int bytes_per_frame() const { return bytes_per_sample_ * num_channels_; }

 private:
  const PcmEncoding encoding_;
  const int num_channels_;
  const int bytes_per_sample_;
  const std::string name_;
  std::string pending_;
  std::vector<float> interleaved_;
  int64_t frames_decoded_ = 0;
};

}  // namespace persona::audio

#endif  // PERSONA_CORE_AUDIO_PCM_DECODER_H_
