#include "core/engine/session_checkpoint.h"

#include <algorithm>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace persona::engine {

absl::Status ValidateCheckpoint(const SessionCheckpoint& checkpoint, const WindowPlan& plan,
                                const model::ModelConfig& config) {
  if (plan.hop_frames < plan.crossfade_frames) {
    return absl::FailedPreconditionError(absl::StrCat("this profile cannot resume a stream: its hop (",
                                                      plan.hop_frames, " frames) is shorter than its crossfade (",
                                                      plan.crossfade_frames, ")"));
  }
  const int64_t j = checkpoint.replay_window;
  if (j < 0) return absl::InvalidArgumentError(absl::StrCat("checkpoint window ", j, " is negative"));
  if (checkpoint.next_frame != plan.ContributionBegin(j + 1)) {
    return absl::InvalidArgumentError(absl::StrCat("checkpoint frame ", checkpoint.next_frame,
                                                   " does not follow window ", j, " of this profile (expected ",
                                                   plan.ContributionBegin(j + 1), ")"));
  }
  if (checkpoint.features.frame != std::max<int64_t>(0, plan.WindowStart(j)) ||
      checkpoint.features.previous_row.size() != static_cast<size_t>(audio::kNumMels)) {
    return absl::InvalidArgumentError(absl::StrCat("checkpoint feature state at frame ", checkpoint.features.frame,
                                                   " does not start window ", j));
  }
  const size_t tokens = static_cast<size_t>(config.tokens_per_window());
  const size_t layers = static_cast<size_t>(config.rvq.num_style_layers());
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    const bool styled = part != static_cast<int>(motion::BodyPart::kFace);
    const size_t style_expected = styled ? tokens * layers : 0;
    if (checkpoint.content_tokens[part].size() != tokens || checkpoint.style_tokens[part].size() != style_expected) {
      return absl::InvalidArgumentError(absl::StrCat("checkpoint part ", part, " has ",
                                                     checkpoint.content_tokens[part].size(), " content and ",
                                                     checkpoint.style_tokens[part].size(),
                                                     " style tokens; this model's windows have ", tokens, " and ",
                                                     style_expected));
    }
    for (const auto* list : {&checkpoint.content_tokens[part], &checkpoint.style_tokens[part]}) {
      for (int32_t token : *list) {
        if (token < 0 || token >= config.rvq.num_codes) {
          return absl::InvalidArgumentError(absl::StrCat("checkpoint token ", token, " is outside this model's [0, ",
                                                         config.rvq.num_codes, ")"));
        }
      }
    }
  }
  if (checkpoint.assembler.smoothed.size() != static_cast<size_t>(motion::kFrameFeatureDims)) {
    return absl::InvalidArgumentError("checkpoint post-processing state has the wrong size");
  }
  const size_t history = plan.handover_decay_frames > 0 ? 2 * static_cast<size_t>(motion::kFrameFeatureDims) : 0;
  if (checkpoint.handover_history.size() != history) {
    return absl::InvalidArgumentError(absl::StrCat("checkpoint handover history holds ",
                                                   checkpoint.handover_history.size(), " values; this profile needs ",
                                                   history));
  }
  return absl::OkStatus();
}

int64_t CheckpointIntervalWindows(const WindowPlan& plan) {
  return std::max(1, motion::kFrameRateHz / plan.hop_frames);
}

double ReplayMarginSeconds() { return 0.05; }

int64_t ReplayInputSample(const SessionCheckpoint& checkpoint, int sample_rate_hz) {
  const int64_t start_16k = audio::ResumeSample(checkpoint.features.frame);
  if (sample_rate_hz == audio::kSampleRateHz) return start_16k;
  // Input samples that start a whole 16 kHz sample: multiples of `step`.
  const int64_t step = sample_rate_hz / std::gcd(sample_rate_hz, audio::kSampleRateHz);
  const int64_t margin_16k = static_cast<int64_t>(ReplayMarginSeconds() * audio::kSampleRateHz);
  const int64_t wanted = std::max<int64_t>(0, start_16k - margin_16k) * sample_rate_hz / audio::kSampleRateHz;
  return wanted / step * step;
}

int64_t InputSampleTo16k(int64_t input_sample, int sample_rate_hz) {
  return input_sample * audio::kSampleRateHz / sample_rate_hz;
}

double ReplayStartSeconds(const SessionCheckpoint& checkpoint) {
  return static_cast<double>(checkpoint.features.frame) / audio::kMotionFrameRateHz;
}

}  // namespace persona::engine
