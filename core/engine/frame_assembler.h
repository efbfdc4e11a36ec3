// FrameAssembler: turns final blended feature frames (the data layer's
// 421-d layout) into SMPL-X output frames, with the paper's post-processing
// (the lower part's translation deltas integrated by cumulative sum and
// high-pass filtered, so hour-long streams do not drift) and the service's
// idle behaviour: once the audio has been silent for a while the avatar
// settles towards its speaker's rest pose (most of the motion's deviation
// from it removed, the rest low-pass filtered, so it breathes rather than
// freezes), and it comes back within a quarter second when speech returns.
// A person who stops talking stops gesturing; the model, trained on a
// minute of continuous speech, has never seen a long silence
// (docs/model.md, "Silence").
//
// Streaming and stateful (filters); not thread-safe, owned by one Session.
#ifndef PERSONA_CORE_ENGINE_FRAME_ASSEMBLER_H_
#define PERSONA_CORE_ENGINE_FRAME_ASSEMBLER_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "core/engine/frame_sink.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {

struct PostprocessOptions {
  // One-pole high-pass cutoff on the integrated x/z position.
  double translation_highpass_hz = 0.05;
  // Audio RMS (linear, full scale 1) below which a frame counts as silent
  // (-40 dBFS).
  double silence_rms = 0.01;
  // Silence must last this long before the avatar starts to settle; pauses
  // between phrases are shorter and keep the model's motion.
  double silence_onset_seconds = 0.5;
  // Time to settle fully, and to come back when speech returns.
  double idle_in_seconds = 1.0;
  double idle_out_seconds = 0.25;
  // Share of the motion's deviation from the rest pose removed when settled.
  double idle_depth = 0.85;
  // Low-pass cutoff applied to what remains while settled.
  double silence_lowpass_hz = 1.5;
};

// The filters' state between two frames: what a resumed session continues
// from (SessionCheckpoint). A value type.
struct FrameAssemblerState {
  bool first = true;  // No frame converted yet.
  double position_x = 0, position_z = 0;
  int64_t silent_run = 0;
  double idle_weight = 0;
  std::vector<float> smoothed = std::vector<float>(motion::kFrameFeatureDims, 0.0f);
};

class FrameAssembler {
 public:
  // `rest_pose`: kFrameFeatureDims denormalised features the avatar settles
  // towards (GestureModel::RestPose); empty = settle in place (low-pass only).
  FrameAssembler(const PostprocessOptions& options, std::vector<float> rest_pose);

  // Converts the next frame (frames must come in index order). `audio_rms`
  // is the frame's audio RMS, for silence detection.
  OutputFrame Next(int64_t index, const float* features, float audio_rms);

  FrameAssemblerState state() const;
  // Continues from a state() of an assembler with the same options and rest
  // pose. INVALID_ARGUMENT for a state of the wrong shape.
  absl::Status Restore(const FrameAssemblerState& state);

 private:
  PostprocessOptions options_;
  std::vector<float> rest_pose_;
  double highpass_alpha_;
  double lowpass_beta_;
  double idle_in_step_;
  double idle_out_step_;
  int64_t onset_frames_;
  bool first_ = true;
  double position_x_ = 0, position_z_ = 0;  // High-passed integrated position.
  int64_t silent_run_ = 0;
  double idle_weight_ = 0;  // In [0, 1]: how settled the avatar is.
  std::vector<float> smoothed_;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_FRAME_ASSEMBLER_H_
