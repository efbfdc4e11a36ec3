// FrameAssembler: turns final blended feature frames (the data layer's
// 421-d layout) into SMPL-X output frames, with the paper's post-processing:
// the lower part's translation deltas are integrated by cumulative sum and
// high-pass filtered (so hour-long streams do not drift), and during silence
// the motion is low-pass filtered so the avatar settles into calm idle motion
// instead of jittering (the model's slow motion still passes, so it does not
// freeze).
//
// Streaming and stateful (filters); not thread-safe, owned by one Session.
#ifndef PERSONA_CORE_ENGINE_FRAME_ASSEMBLER_H_
#define PERSONA_CORE_ENGINE_FRAME_ASSEMBLER_H_

#include <cstdint>
#include <vector>

#include "core/engine/frame_sink.h"

namespace persona::engine {

struct PostprocessOptions {
  // One-pole high-pass cutoff on the integrated x/z position.
  double translation_highpass_hz = 0.05;
  // Audio RMS (linear, full scale 1) below which a frame counts as silent.
  double silence_rms = 0.01;
  // Silence must last this long before smoothing starts, and smoothing
  // fades in (and out when speech returns) over silence_fade_seconds.
  double silence_onset_seconds = 0.2;
  double silence_fade_seconds = 0.5;
  // Low-pass cutoff applied to the motion while silent.
  double silence_lowpass_hz = 1.5;
};

class FrameAssembler {
 public:
  explicit FrameAssembler(const PostprocessOptions& options);

  // Converts the next frame (frames must come in index order). `audio_rms`
  // is the frame's audio RMS, for silence detection.
  OutputFrame Next(int64_t index, const float* features, float audio_rms);

  // How much of the silence smoothing applied to the last frame, in [0, 1].
  double silence_weight() const { return silence_weight_; }

 private:
  PostprocessOptions options_;
  double highpass_alpha_;
  double lowpass_beta_;
  double fade_step_;
  int64_t onset_frames_;
  bool first_ = true;
  double position_x_ = 0, position_z_ = 0;  // High-passed integrated position.
  int64_t silent_run_ = 0;
  double silence_weight_ = 0;
  std::vector<float> smoothed_;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_FRAME_ASSEMBLER_H_
