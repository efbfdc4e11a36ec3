// Reading and writing audio files through libsndfile (WAV PCM16/24/32 and
// float, FLAC, Ogg Vorbis/Opus, AIFF: whatever the library reads), plus
// downmixing and the 16 kHz mono load every model input starts from.
// Functions share no state and are thread-safe.
#ifndef PERSONA_CORE_AUDIO_AUDIO_FILE_H_
#define PERSONA_CORE_AUDIO_AUDIO_FILE_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace persona::audio {

// Decoded audio: interleaved float samples in [-1, 1] (PCM is scaled by
// 1/32768 for 16 bits, as libsndfile does). A value type; not synchronised.
struct AudioBuffer {
  int sample_rate_hz = 0;
  int num_channels = 0;
  std::vector<float> samples;  // Interleaved, num_frames() * num_channels.

  int64_t num_frames() const { return num_channels > 0 ? samples.size() / num_channels : 0; }
};

// Reads any file libsndfile reads. INVALID_ARGUMENT, the message starting
// with the file name, for unreadable or unsupported data, zero-length audio
// and NaN/Inf samples; NOT_FOUND for a missing file.
absl::StatusOr<AudioBuffer> ReadAudioFile(const std::string& path);
absl::StatusOr<AudioBuffer> ReadAudioBytes(absl::string_view bytes, absl::string_view name);

// Decodes an in-memory audio file piece by piece, so that a long upload is
// never held decoded as a whole (the server's Generate). The file's length
// is known from its header before decoding. Not thread-safe; `bytes` must
// outlive the reader.
class AudioBytesReader {
 public:
  // INVALID_ARGUMENT, naming the file, when libsndfile cannot read it or its
  // channel count or rate is unsupported.
  static absl::StatusOr<std::unique_ptr<AudioBytesReader>> Open(absl::string_view bytes, absl::string_view name);
  ~AudioBytesReader();

  int sample_rate_hz() const { return sample_rate_hz_; }
  int num_channels() const { return num_channels_; }
  // From the header: exact for PCM/FLAC, libsndfile's count for Ogg; -1
  // when the header does not say (a FLAC written to a pipe).
  int64_t num_frames() const { return num_frames_; }
  // num_frames() in seconds; nullopt when unknown (decoding finds out).
  std::optional<double> duration_seconds() const {
    if (num_frames_ < 0) return std::nullopt;
    return static_cast<double>(num_frames_) / sample_rate_hz_;
  }

  // Decodes up to `max_frames` frames, downmixed to mono, into `mono`
  // (replacing its contents); an empty result means the end of the file.
  // INVALID_ARGUMENT for decoding errors and NaN/Inf samples.
  absl::Status ReadMono(int64_t max_frames, std::vector<float>* mono);

 private:
  struct State;
  explicit AudioBytesReader(std::unique_ptr<State> state);

  std::unique_ptr<State> state_;
  int sample_rate_hz_ = 0;
  int num_channels_ = 0;
  int64_t num_frames_ = 0;
  int64_t frames_read_ = 0;
};

// The per-frame mean of the channels (a copy for mono).
std::vector<float> Downmix(const AudioBuffer& audio);
// The same on raw interleaved samples, writing num_frames values to `mono`;
// shared with PcmDecoder so files and streams downmix identically.
void DownmixInterleaved(const float* interleaved, int64_t num_frames, int num_channels, float* mono);

// Read, downmix and resample to 16 kHz (StreamingResampler).
absl::StatusOr<std::vector<float>> LoadMono16k(const std::string& path);
absl::StatusOr<std::vector<float>> LoadMono16kBytes(absl::string_view bytes, absl::string_view name);

enum class AudioFileFormat { kWavPcm16, kWavFloat32, kFlac, kOggVorbis };

// Encodes `audio` in `format` (PCM formats clip to [-1, 1]).
// INVALID_ARGUMENT for an empty or inconsistent buffer.
absl::StatusOr<std::string> EncodeAudio(const AudioBuffer& audio, AudioFileFormat format);
absl::Status WriteAudioFile(const std::string& path, const AudioBuffer& audio, AudioFileFormat format);

}  // namespace persona::audio

#endif  // PERSONA_CORE_AUDIO_AUDIO_FILE_H_
