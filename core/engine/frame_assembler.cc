#include "core/engine/frame_assembler.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/motion/body_parts.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {
namespace {

constexpr double kFrameRateHz = motion::kFrameRateHz;
constexpr int kTranslationDelta[] = {motion::kTranslationFeatureOffset, motion::kTranslationFeatureOffset + 2};

// A smooth ramp: 0 at 0, 1 at 1, flat at both ends.
double SmoothStep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}

}  // namespace

FrameAssembler::FrameAssembler(const PostprocessOptions& options, std::vector<float> rest_pose)
    : options_(options), rest_pose_(std::move(rest_pose)), smoothed_(motion::kFrameFeatureDims, 0.0f) {
  const double dt = 1.0 / kFrameRateHz;
  const double rc = 1.0 / (2.0 * M_PI * options.translation_highpass_hz);
  highpass_alpha_ = rc / (rc + dt);
  lowpass_beta_ = std::exp(-2.0 * M_PI * options.silence_lowpass_hz * dt);
  idle_in_step_ = 1.0 / std::max(1.0, options.idle_in_seconds * kFrameRateHz);
  idle_out_step_ = 1.0 / std::max(1.0, options.idle_out_seconds * kFrameRateHz);
  onset_frames_ = static_cast<int64_t>(std::lround(options.silence_onset_seconds * kFrameRateHz));
  if (rest_pose_.size() != static_cast<size_t>(motion::kFrameFeatureDims)) rest_pose_.clear();
}

FrameAssemblerState FrameAssembler::state() const {
  return FrameAssemblerState{first_, position_x_, position_z_, silent_run_, idle_weight_, smoothed_};
}

absl::Status FrameAssembler::Restore(const FrameAssemblerState& state) {
  if (state.smoothed.size() != static_cast<size_t>(motion::kFrameFeatureDims) || state.silent_run < 0 ||
      !(state.idle_weight >= 0 && state.idle_weight <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("frame assembler state: ", state.smoothed.size(),
                                                   " smoothed values (expected ", motion::kFrameFeatureDims,
                                                   "), silent run ", state.silent_run, ", idle weight ",
                                                   state.idle_weight));
  }
  first_ = state.first;
  position_x_ = state.position_x;
  position_z_ = state.position_z;
  silent_run_ = state.silent_run;
  idle_weight_ = state.idle_weight;
  smoothed_ = state.smoothed;
  return absl::OkStatus();
}

OutputFrame FrameAssembler::Next(int64_t index, const float* features, float audio_rms) {
  silent_run_ = audio_rms < options_.silence_rms ? silent_run_ + 1 : 0;
  idle_weight_ = silent_run_ > onset_frames_ ? std::min(1.0, idle_weight_ + idle_in_step_)
                                             : std::max(0.0, idle_weight_ - idle_out_step_);
  const double settle = SmoothStep(idle_weight_);
  std::vector<float> frame(features, features + motion::kFrameFeatureDims);
  if (settle > 0 && !rest_pose_.empty()) {
    const double keep = 1.0 - options_.idle_depth * settle;
    for (int d = 0; d < motion::kFrameFeatureDims; ++d) frame[d] = rest_pose_[d] + keep * (frame[d] - rest_pose_[d]);
    // Horizontal translation deltas settle to standing still, not to the
    // rest pose's mean step.
    for (int d : kTranslationDelta) frame[d] = static_cast<float>(keep * features[d]);
  }
  for (int d = 0; d < motion::kFrameFeatureDims; ++d) {
    smoothed_[d] = first_ ? frame[d]
                          : static_cast<float>(lowpass_beta_ * smoothed_[d] + (1 - lowpass_beta_) * frame[d]);
    frame[d] = static_cast<float>((1 - settle) * frame[d] + settle * smoothed_[d]);
  }

  OutputFrame out;
  out.index = index;
  motion::FeatureFrameToPose(frame.data(), out.poses.data(), out.expressions.data());
  const float* translation = frame.data() + motion::kTranslationFeatureOffset;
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
