// Measures of whether motion follows the speech and moves like a person
// (docs/training.md, "Listening measures"), torch-free. They complement the
// paper's metrics (metrics.h), which a model can satisfy while ignoring the
// voice:
//   * lip sync: Pearson r of the jaw opening with the audio RMS, and of a
//     linear "mouth read-out" (least squares from the 100 expressions and
//     the jaw opening to the RMS, fitted on real training frames only) with
//     the RMS;
//   * beat alignment gain: BC minus the mean BC over circular shifts of the
//     audio onsets by at least a second, so that dense motion beats which
//     ignore the audio score zero;
//   * rest in silence: the upper body's speed in long silences over its
//     speed in speech;
//   * jitter: mean |acceleration| / mean speed of a part's joints (1/s),
//     and the share of the wrists' velocity power in 3-8 Hz (the content
//     token rate of 7.5 Hz shows there);
//   * join visibility: mean |acceleration| on the frames where sliding
//     windows hand over, over that elsewhere.
// Positions are MetricJointPositions (frames x 55 x 3, root translation
// removed). All functions are pure and thread-safe.
#ifndef PERSONA_CORE_TRAIN_LISTENING_METRICS_H_
#define PERSONA_CORE_TRAIN_LISTENING_METRICS_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/motion/motion_clip.h"
#include "core/train/metrics.h"

namespace persona::train {

// RMS of each 30 fps frame's 16 kHz samples (frame t covers
// [MotionFrameStartSample(t), MotionFrameStartSample(t + 1))); 0 past the
// end of the audio.
std::vector<float> FrameRms(absl::Span<const float> audio_16k, int frames);

// Jaw opening per frame: the rotation angle (rad) of the jaw joint.
std::vector<float> JawOpening(const motion::MotionClip& clip);

// Pearson correlation of two equally long series; nothing when either is
// constant or they have fewer than 3 values.
std::optional<double> PearsonR(absl::Span<const float> a, absl::Span<const float> b);

// A linear read-out of loudness from the face: weights over the 100
// expressions, the jaw opening and a bias. A value type.
class MouthReadout {
 public:
  static constexpr int kRegressors = motion::kNumExpressions + 2;

  // Ridge-regularised least squares (lambda = 1e-3 times the mean diagonal)
  // over every frame of `clips` against `rms` (one series per clip, as long
  // as its clip). INVALID_ARGUMENT for mismatched lengths or fewer frames
  // than regressors.
  static absl::StatusOr<MouthReadout> Fit(const std::vector<const motion::MotionClip*>& clips,
                                          const std::vector<std::vector<float>>& rms);

  // The read-out per frame of `clip`.
  std::vector<float> Apply(const motion::MotionClip& clip) const;

 private:
  std::vector<double> weights_;  // kRegressors: expressions, jaw opening, bias.
};

// BC and the beat alignment gain of one sequence (same inputs and options
// as BeatConsistency). A value type.
struct BeatAlignment {
  double bc = 0;
  double shifted_bc = 0;  // Mean BC over the circular onset shifts.
  double gain = 0;        // bc - shifted_bc.
};
// Shifts are every `shift_step_seconds` in [min_shift, L - min_shift], L
// the trimmed duration. Nothing when BC is not defined or L < 2 min_shift.
std::optional<BeatAlignment> BeatAlignmentGain(absl::Span<const float> positions, int frames,
                                               absl::Span<const float> audio_16k,
                                               absl::Span<const float> mean_velocity,
                                               const BeatConsistencyOptions& options,
                                               double min_shift_seconds = 1.0, double shift_step_seconds = 0.1);

// Mean joint speed (m/s) of `joints` over the frames t with mask[t] != 0
// (every frame when the mask is empty): |p[t + 1] - p[t]| at frame_rate_hz,
// attributed to frame t. 0 when no frame is selected.
double MeanJointSpeed(absl::Span<const float> positions, int frames, absl::Span<const int> joints,
                      int frame_rate_hz, absl::Span<const uint8_t> mask = {});

// Mean |acceleration| (m/s^2) of `joints` over the masked frames t in
// [1, frames - 1): |p[t + 1] - 2 p[t] + p[t - 1]| at frame_rate_hz^2.
double MeanJointAcceleration(absl::Span<const float> positions, int frames, absl::Span<const int> joints,
                             int frame_rate_hz, absl::Span<const uint8_t> mask = {});

// Mean |acceleration| / mean speed of `joints` (1/s); nothing for a still
// sequence.
std::optional<double> Jitter(absl::Span<const float> positions, int frames, absl::Span<const int> joints,
                             int frame_rate_hz);

// Share of the wrists' (joints 20, 21) velocity power between low_hz and
// high_hz: periodograms of 128-frame Hann-windowed segments (hop 64) of
// each velocity component, DC excluded, summed. Nothing for a sequence
// shorter than a segment or without motion.
std::optional<double> WristBandPowerShare(absl::Span<const float> positions, int frames, int frame_rate_hz,
                                          double low_hz = 3.0, double high_hz = 8.0);

// Frames of long silences: runs of at least min_run_frames frames whose RMS
// is below `threshold`, without each run's first settle_frames (the time a
// speaker takes to come to rest). 1 = counted.
std::vector<uint8_t> LongSilenceFrames(absl::Span<const float> rms, float threshold, int min_run_frames,
                                       int settle_frames);
// Frames of speech: RMS at or above `threshold`.
std::vector<uint8_t> SpeechFrames(absl::Span<const float> rms, float threshold);

// Mean |acceleration| of `joints` on the frames of `band` over that on the
// other frames in [first, last); nothing when either set is empty or still.
std::optional<double> BandAccelerationRatio(absl::Span<const float> positions, int frames,
                                            absl::Span<const int> joints, int frame_rate_hz,
                                            absl::Span<const uint8_t> band, int first, int last);

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_LISTENING_METRICS_H_
