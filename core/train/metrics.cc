#include "core/train/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/motion/skeleton.h"
#include "core/motion/smplx_layout.h"
#include "core/train/onsets.h"

namespace persona::train {
namespace {

constexpr int kJoints = motion::kNumJoints;
constexpr std::array<int, 4> kPartOffsets = {motion::kUpperOffset, motion::kHandsOffset, motion::kLowerOffset,
                                             motion::kFaceOffset};
constexpr std::array<int, 4> kPartDims = {motion::kUpperDims, motion::kHandsDims, motion::kLowerDims,
                                          motion::kFaceDims};

}  // namespace

PartErrors Jrmse(const motion::FeatureSequence& predicted, const motion::FeatureSequence& target) {
  PartErrors errors;
  const int frames = std::min(predicted.num_frames, target.num_frames);
  if (frames == 0) return errors;
  double weight_total = 0;
  for (int part = 0; part < 4; ++part) {
    double sum = 0;
    for (int t = 0; t < frames; ++t) {
      const float* p = predicted.Frame(t) + kPartOffsets[part];
      const float* g = target.Frame(t) + kPartOffsets[part];
      for (int d = 0; d < kPartDims[part]; ++d) {
        const double diff = static_cast<double>(p[d]) - g[d];
        sum += diff * diff;
      }
    }
    errors.part[part] = sum / (static_cast<double>(frames) * kPartDims[part]);
    errors.weighted += kJrmseWeightDims[part] * errors.part[part];
    weight_total += kJrmseWeightDims[part];
  }
  errors.weighted /= weight_total;
  return errors;
}

std::vector<float> MetricJointPositions(const motion::MotionClip& clip, bool zero_global_orient) {
  motion::MotionClip copy = clip;
  std::fill(copy.trans.begin(), copy.trans.end(), 0.0);
  if (zero_global_orient) {
    for (int t = 0; t < copy.num_frames; ++t) {
      std::fill_n(copy.poses.begin() + static_cast<size_t>(t) * motion::kPoseDims + motion::kGlobalOrientOffset, 3,
                  0.0f);
    }
  }
  return motion::SmplxSkeleton::Default().ForwardKinematics(copy);
}

std::vector<int> VelocityMinima(absl::Span<const float> speed, int begin, int end, int order, double threshold) {
  std::vector<int> minima;
  const int n = end - begin;
  auto at = [&](int i) { return speed[begin + std::clamp(i, 0, n - 1)]; };
  for (int i = 0; i < n; ++i) {
    const float value = speed[begin + i];
    bool is_minimum = true;
    // argrelextrema's mode 'clip': neighbours past the ends are the end
    // value itself, so no end frame is ever a strict minimum.
    for (int k = 1; k <= order && is_minimum; ++k) is_minimum = value < at(i - k) && value < at(i + k);
    if (is_minimum && value > threshold) minima.push_back(i);
  }
  return minima;
}

std::vector<float> NormalisedJointSpeeds(absl::Span<const float> positions, int frames,
                                         absl::Span<const float> mean_velocity, int frame_rate_hz) {
  std::vector<float> speeds(static_cast<size_t>(frames) * kJoints, 0.0f);
  if (frames < 2) return speeds;
  const double dt = 1.0 / frame_rate_hz;
  for (int t = 0; t < frames; ++t) {
    const int next = std::min(t + 1, frames - 1), previous = std::max(t - 1, 0);
    const double span = (next - previous) * dt;
    for (int j = 0; j < kJoints; ++j) {
      double norm = 0;
      for (int c = 0; c < 3; ++c) {
        const double v = (positions[(static_cast<size_t>(next) * kJoints + j) * 3 + c] -
                          positions[(static_cast<size_t>(previous) * kJoints + j) * 3 + c]) /
                         span;
        norm += v * v;
      }
      speeds[static_cast<size_t>(t) * kJoints + j] = static_cast<float>(std::sqrt(norm) / mean_velocity[j]);
    }
  }
  return speeds;
}

std::vector<float> MeanJointSpeeds(absl::Span<const float> positions, int frames, int frame_rate_hz) {
  const std::vector<float> ones(kJoints, 1.0f);
  const std::vector<float> speeds = NormalisedJointSpeeds(positions, frames, ones, frame_rate_hz);
  std::vector<float> mean(kJoints, 0.0f);
  for (int j = 0; j < kJoints; ++j) {
    double sum = 0;
    for (int t = 0; t < frames; ++t) sum += speeds[static_cast<size_t>(t) * kJoints + j];
    mean[j] = static_cast<float>(frames > 0 ? sum / frames : 0.0);
  }
  return mean;
}

double AlignmentScore(absl::Span<const double> motion_beat_seconds, absl::Span<const double> audio_beat_seconds,
                      double sigma_seconds) {
  if (motion_beat_seconds.empty() || audio_beat_seconds.empty()) return 0.0;
  double sum = 0;
  for (double audio : audio_beat_seconds) {
    double nearest = std::numeric_limits<double>::infinity();
    for (double beat : motion_beat_seconds) nearest = std::min(nearest, std::abs(beat - audio));
    sum += std::exp(-(nearest * nearest) / (2 * sigma_seconds * sigma_seconds));
  }
  return sum / static_cast<double>(audio_beat_seconds.size());
}

std::optional<BeatEvents> FindBeatEvents(absl::Span<const float> positions, int frames,
                                         absl::Span<const float> audio_16k, absl::Span<const float> mean_velocity,
                                         const BeatConsistencyOptions& options) {
  const int begin = options.trim_frames, end = frames - options.trim_frames;
  if (end - begin <= 2 * options.extrema_order) return std::nullopt;
  const double samples_per_frame = static_cast<double>(options.sample_rate_hz) / options.frame_rate_hz;
  const int64_t audio_length =
      std::min<int64_t>(static_cast<int64_t>(audio_16k.size()), static_cast<int64_t>(samples_per_frame * frames));
  const int64_t audio_offset = static_cast<int64_t>(options.trim_frames * samples_per_frame);
  if (audio_length - 2 * audio_offset <= 0) return std::nullopt;
  OnsetOptions onset_options;
  onset_options.sample_rate_hz = options.sample_rate_hz;
  BeatEvents events;
  events.onsets = DetectOnsets(audio_16k.subspan(audio_offset, audio_length - 2 * audio_offset), onset_options);
  if (events.onsets.empty()) return std::nullopt;
  events.duration_seconds = static_cast<double>(end - begin) / options.frame_rate_hz;

  const std::vector<float> speeds = NormalisedJointSpeeds(positions, frames, mean_velocity, options.frame_rate_hz);
  std::vector<float> joint_speed(frames);
  for (int joint : options.joints) {
    for (int t = 0; t < frames; ++t) joint_speed[t] = speeds[static_cast<size_t>(t) * kJoints + joint];
    std::vector<double>& beats = events.motion_beats.emplace_back();
    for (int frame : VelocityMinima(joint_speed, begin, end, options.extrema_order, options.velocity_threshold)) {
      beats.push_back(static_cast<double>(frame) / options.frame_rate_hz);
    }
  }
  return events;
}

double ScoreBeats(const BeatEvents& events, absl::Span<const double> onsets, double sigma_seconds) {
  if (events.motion_beats.empty()) return 0.0;
  double total = 0;
  for (const std::vector<double>& beats : events.motion_beats) total += AlignmentScore(beats, onsets, sigma_seconds);
  return total / static_cast<double>(events.motion_beats.size());
}

std::optional<double> BeatConsistency(absl::Span<const float> positions, int frames,
                                      absl::Span<const float> audio_16k, absl::Span<const float> mean_velocity,
                                      const BeatConsistencyOptions& options) {
  std::optional<BeatEvents> events = FindBeatEvents(positions, frames, audio_16k, mean_velocity, options);
  if (!events) return std::nullopt;
  return ScoreBeats(*events, events->onsets, options.sigma_seconds);
}

void L1Diversity::Add(absl::Span<const float> positions, int frames) {
  if (frames == 0) return;
  const int dims = kJoints * 3;
  std::vector<double> mean(dims, 0.0);
  for (int t = 0; t < frames; ++t) {
    for (int d = 0; d < dims; ++d) mean[d] += positions[static_cast<size_t>(t) * dims + d];
  }
  for (double& m : mean) m /= frames;
  for (int t = 0; t < frames; ++t) {
    for (int d = 0; d < dims; ++d) sum_ += std::abs(positions[static_cast<size_t>(t) * dims + d] - mean[d]);
  }
  frames_ += frames;
}

}  // namespace persona::train
