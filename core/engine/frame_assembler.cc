#include "core/engine/frame_assembler.h"

#include <algorithm>
#include <cmath>

#include "core/motion/body_parts.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {
namespace {

constexpr double kFrameRateHz = motion::kFrameRateHz;
// Lower part: 9 joints x rot6d, then [dx, y, dz].
constexpr int kTranslationOffset = 54;

}  // namespace

FrameAssembler::FrameAssembler(const PostprocessOptions& options)
    : options_(options),
      smoothed_(motion::kFrameFeatureDims, 0.0f) {
  const double dt = 1.0 / kFrameRateHz;
  const double rc = 1.0 / (2.0 * M_PI * options.translation_highpass_hz);
  highpass_alpha_ = rc / (rc + dt);
  lowpass_beta_ = std::exp(-2.0 * M_PI * options.silence_lowpass_hz * dt);
  fade_step_ = 1.0 / std::max(1.0, options.silence_fade_seconds * kFrameRateHz);
  onset_frames_ = static_cast<int64_t>(std::lround(options.silence_onset_seconds * kFrameRateHz));
}

OutputFrame FrameAssembler::Next(int64_t index, const float* features, float audio_rms) {
  // Silence weight: ramps up after the onset delay, down as speech returns.
  silent_run_ = audio_rms < options_.silence_rms ? silent_run_ + 1 : 0;
  silence_weight_ = silent_run_ > onset_frames_ ? std::min(1.0, silence_weight_ + fade_step_)
                                                : std::max(0.0, silence_weight_ - fade_step_);
  std::vector<float> frame(features, features + motion::kFrameFeatureDims);
  for (int d = 0; d < motion::kFrameFeatureDims; ++d) {
    smoothed_[d] = first_ ? frame[d]
                          : static_cast<float>(lowpass_beta_ * smoothed_[d] + (1 - lowpass_beta_) * frame[d]);
    frame[d] = static_cast<float>((1 - silence_weight_) * frame[d] + silence_weight_ * smoothed_[d]);
  }

  OutputFrame out;
  out.index = index;
  motion::FeatureFrameToPose(frame.data(), out.poses.data(), out.expressions.data());
  const float* translation = frame.data() + motion::PartOffset(motion::BodyPart::kLower) + kTranslationOffset;
  if (first_) {
    position_x_ = 0;
    position_z_ = 0;
  } else {
    // hp[t] = a (hp[t-1] + x[t] - x[t-1]) with x[t] - x[t-1] the model's delta.
    position_x_ = highpass_alpha_ * (position_x_ + translation[0]);
    position_z_ = highpass_alpha_ * (position_z_ + translation[2]);
  }
  out.transl = {static_cast<float>(position_x_), translation[1], static_cast<float>(position_z_)};
  first_ = false;
  return out;
}

}  // namespace persona::engine
