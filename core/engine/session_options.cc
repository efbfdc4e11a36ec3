#include "core/engine/session_options.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace persona::engine {

absl::Status ValidateAudioFormat(int64_t sample_rate_hz, int64_t num_channels) {
  if (sample_rate_hz < kMinSampleRateHz || sample_rate_hz > kMaxSampleRateHz) {
    return absl::InvalidArgumentError(absl::StrCat("audio.sample_rate_hz ", sample_rate_hz, " not supported (",
                                                   kMinSampleRateHz, "..", kMaxSampleRateHz, ")"));
  }
  if (num_channels < 1 || num_channels > kMaxAudioChannels) {
    return absl::InvalidArgumentError(
        absl::StrCat("audio.num_channels ", num_channels, " not supported (1..", kMaxAudioChannels, ")"));
  }
  return absl::OkStatus();
}

absl::Status ValidateWordTiming(const WordTiming& word) {
  // Written so that NaN fails every comparison.
  if (!(word.start_seconds >= 0) || !(word.end_seconds >= word.start_seconds) || !std::isfinite(word.end_seconds)) {
    return absl::InvalidArgumentError(
        absl::StrCat("word '", word.word, "' has bad times [", word.start_seconds, ", ", word.end_seconds, "]"));
  }
  return absl::OkStatus();
}

}  // namespace persona::engine
