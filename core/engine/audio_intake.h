// AudioIntake: a session's audio front end. It turns what the client sends
// (PCM bytes in the session's encoding and channel count, or mono float
// samples, at the session's rate) into 16 kHz mono samples for the feature
// extractor, refusing NaN/Inf samples and streams past their audio limit.
//
// Not thread-safe: a Session owns one and uses it under its input lock,
// outside the lock the worker takes, because resampling is the costly part
// of a push.
#ifndef PERSONA_CORE_ENGINE_AUDIO_INTAKE_H_
#define PERSONA_CORE_ENGINE_AUDIO_INTAKE_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

#include "core/audio/pcm_decoder.h"
#include "core/audio/resampler.h"
#include "core/engine/session_options.h"

namespace persona::engine {

class AudioIntake {
 public:
  // INVALID_ARGUMENT for a format ValidateAudioFormat refuses.
  // `first_input_sample`: the stream's sample (per channel) the first one
  // pushed is (a resumed session's replay), for the audio limit.
  static absl::StatusOr<std::unique_ptr<AudioIntake>> Create(const AudioFormat& format,
                                                             double max_stream_audio_seconds,
                                                             int64_t first_input_sample = 0);

  // Decodes raw PCM bytes (any split) and appends the 16 kHz samples that are
  // ready to `samples_16k`.
  absl::Status PushPcm(absl::string_view pcm, std::vector<float>* samples_16k);
  // The same for mono float samples at the session's rate.
  absl::Status PushMono(absl::Span<const float> mono, std::vector<float>* samples_16k);
  // No more audio: appends the resampler's tail. INVALID_ARGUMENT for a
  // partial trailing PCM frame.
  absl::Status Finish(std::vector<float>* samples_16k);

 private:
  AudioIntake(const AudioFormat& format, double max_stream_audio_seconds, int64_t first_input_sample,
              std::unique_ptr<audio::StreamingResampler> resampler);

  const int sample_rate_hz_;
  const double max_stream_audio_seconds_;
  const int64_t first_input_sample_;
  audio::PcmDecoder decoder_;
  std::unique_ptr<audio::StreamingResampler> resampler_;
  std::vector<float> decoded_;  // Reused between pushes.
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_AUDIO_INTAKE_H_
