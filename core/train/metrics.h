// Objective metrics of paper Appendix D that need no network, torch-free:
// JRMSE per body part and its dimension-weighted aggregate, beat
// consistency (BC) and L1 diversity on forward-kinematics joint positions.
// FGD (features from the RVQ-VAE encoder) lives in evaluator.h.
//
// BC follows EMAGE's utils/metric.py (what the paper's baselines report;
// ../shared/reference/model.md section 5), with these choices where the
// sources disagree:
//   * velocity threshold 0.3 (utils/metric.py) rather than 0.10
//     (emage_evaltools), and the predicted global orientation kept
//     (utils/metric.py) rather than zeroed: the paper's BC table compares
//     against numbers produced by utils/metric.py;
//   * the threshold is tested at the beat's own frame; utils/metric.py
//     tests the window-relative index against absolute ones (a bug);
//   * the score of a sequence is GAHR: the mean over audio onsets of
//     exp(-d^2 / (2 sigma^2)), d the distance to the nearest motion beat
//     (sigma 0.3 s), averaged over the 13 upper-body joints, a joint with
//     no beats scoring 0; sequences are weighted by (frames - 2 trim).
// All functions are thread-safe.
#ifndef PERSONA_CORE_TRAIN_METRICS_H_
#define PERSONA_CORE_TRAIN_METRICS_H_

#include <array>
#include <optional>
#include <vector>

#include "absl/types/span.h"
#include "core/motion/body_parts.h"
#include "core/motion/motion_clip.h"

namespace persona::train {

// ---- JRMSE (Appendix D.1) on un-normalised 421-d features.

// Per-part dimensions of Appendix D's weights: face 100, upper 78,
// hands 180, lower 57 (our face part has 106 dims: its JRMSE averages all
// of them, the weight stays the paper's).
inline constexpr std::array<int, 4> kJrmseWeightDims = {78, 180, 57, 100};  // upper, hands, lower, face

struct PartErrors {
  std::array<double, 4> part = {0, 0, 0, 0};  // upper, hands, lower, face
  double weighted = 0;
};
// Mean squared error per part over frames [0, frames) of two sequences.
PartErrors Jrmse(const motion::FeatureSequence& predicted, const motion::FeatureSequence& target);

// ---- Joint positions.

// Joint positions (frames x 55 x 3, metres) by the approximate skeleton's
// forward kinematics, with the root translation removed (BC and diversity
// ignore it) and optionally the global orientation zeroed.
std::vector<float> MetricJointPositions(const motion::MotionClip& clip, bool zero_global_orient);

// ---- Beat consistency (Appendix D.4).

struct BeatConsistencyOptions {
  double velocity_threshold = 0.3;
  int extrema_order = 7;        // argrelextrema(np.less, order=7).
  double sigma_seconds = 0.3;
  int trim_frames = 60;         // 2 s cut at both ends.
  bool zero_global_orient = false;
  int frame_rate_hz = 30;
  int sample_rate_hz = 16000;
  std::vector<int> joints = {3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};  // Upper body.
};

// Per joint, the frames (relative to `begin`) in [begin, end) of strict
// local minima over `order` neighbours each side (numpy's argrelextrema
// with np.less and mode 'clip') whose speed exceeds `threshold`.
std::vector<int> VelocityMinima(absl::Span<const float> speed, int begin, int end, int order, double threshold);

// Normalised joint speeds (frames x 55): central differences (forward and
// backward at the ends) at frame_rate_hz, norm per joint, divided by
// `mean_velocity` (55, BEAT2's mean_vel_smplxflame_30.npy).
std::vector<float> NormalisedJointSpeeds(absl::Span<const float> positions, int frames,
                                         absl::Span<const float> mean_velocity, int frame_rate_hz);

// Mean speed per joint over frames (the fallback for mean_velocity when
// BEAT2's file is not given).
std::vector<float> MeanJointSpeeds(absl::Span<const float> positions, int frames, int frame_rate_hz);

// GAHR(motion_beats, audio_beats, sigma); 0 when there is no motion beat.
double AlignmentScore(absl::Span<const double> motion_beat_seconds, absl::Span<const double> audio_beat_seconds,
                      double sigma_seconds);

// What BC compares: per joint of options.joints the motion beats, and the
// audio onsets, in seconds from the start of the trimmed span, which lasts
// duration_seconds. A value type.
struct BeatEvents {
  std::vector<std::vector<double>> motion_beats;
  std::vector<double> onsets;
  double duration_seconds = 0;
};
// Nothing when the trimmed sequence is empty or its audio has no onset.
std::optional<BeatEvents> FindBeatEvents(absl::Span<const float> positions, int frames,
                                         absl::Span<const float> audio_16k, absl::Span<const float> mean_velocity,
                                         const BeatConsistencyOptions& options);
// The mean over joints of AlignmentScore(motion beats, onsets).
double ScoreBeats(const BeatEvents& events, absl::Span<const double> onsets, double sigma_seconds);

// BC of one sequence: joint positions (frames x 55 x 3), its audio (16 kHz,
// sample 0 at frame 0). Nothing when the trimmed sequence is empty or its
// audio has no onset.
std::optional<double> BeatConsistency(absl::Span<const float> positions, int frames,
                                      absl::Span<const float> audio_16k, absl::Span<const float> mean_velocity,
                                      const BeatConsistencyOptions& options);

// ---- L1 diversity (model.md section 5, L1div).

// Accumulates sum |x - mean_t(x)| over each sequence's joint positions
// (frames x 165) and divides by the total frame count.
class L1Diversity {
 public:
  void Add(absl::Span<const float> positions, int frames);
  double Value() const { return frames_ > 0 ? sum_ / frames_ : 0.0; }

 private:
  double sum_ = 0;
  int64_t frames_ = 0;
};

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_METRICS_H_
