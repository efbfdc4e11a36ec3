#include "core/engine/audio_intake.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"

#include "core/audio/features.h"
#include "core/util/status_macros.h"

namespace persona::engine {

absl::StatusOr<std::unique_ptr<AudioIntake>> AudioIntake::Create(const AudioFormat& format,
                                                                 double max_stream_audio_seconds,
                                                                 int64_t first_input_sample) {
  PERSONA_RETURN_IF_ERROR(ValidateAudioFormat(format.sample_rate_hz, format.num_channels));
  PERSONA_ASSIGN_OR_RETURN(auto resampler,
                           audio::StreamingResampler::Create(format.sample_rate_hz, audio::kSampleRateHz));
  return std::unique_ptr<AudioIntake>(new AudioIntake(format, max_stream_audio_seconds, first_input_sample, std::move(resampler)));
}

AudioIntake::AudioIntake(const AudioFormat& format, double max_stream_audio_seconds, int64_t first_input_sample,
                         std::unique_ptr<audio::StreamingResampler> resampler)
    : sample_rate_hz_(format.sample_rate_hz),
      max_stream_audio_seconds_(max_stream_audio_seconds),
      first_input_sample_(first_input_sample),
      decoder_(format.encoding, format.num_channels),
      resampler_(std::move(resampler)) {}

absl::Status AudioIntake::PushPcm(absl::string_view pcm, std::vector<float>* samples_16k) {
  decoded_.clear();
  PERSONA_RETURN_IF_ERROR(decoder_.Decode(pcm, &decoded_));
  return PushMono(decoded_, samples_16k);
}

absl::Status AudioIntake::PushMono(absl::Span<const float> mono, std::vector<float>* samples_16k) {
  for (float sample : mono) {
    if (!std::isfinite(sample)) return absl::InvalidArgumentError("audio holds NaN or Inf samples");
  }
  const double seconds_after =
      static_cast<double>(first_input_sample_ + resampler_->input_samples() + static_cast<int64_t>(mono.size())) /
      sample_rate_hz_;
  if (seconds_after > max_stream_audio_seconds_) {
    return absl::OutOfRangeError(absl::StrCat("stream exceeds the maximum of ", max_stream_audio_seconds_,
                                              " s of audio (max_stream_audio_seconds)"));
  }
  return resampler_->Process(mono, samples_16k);
}

absl::Status AudioIntake::Finish(std::vector<float>* samples_16k) {
  PERSONA_RETURN_IF_ERROR(decoder_.Finish());
  return resampler_->Flush(samples_16k);
}

}  // namespace persona::engine
