#include "core/train/listening_metrics.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/audio/features.h"
#include "core/motion/smplx_layout.h"

namespace persona::train {
namespace {

constexpr int kJoints = motion::kNumJoints;
constexpr int kLeftWrist = 20, kRightWrist = 21;
constexpr int kSegmentFrames = 128;

double Component(absl::Span<const float> positions, int t, int joint, int c) {
  return positions[(static_cast<size_t>(t) * kJoints + joint) * 3 + c];
}

bool Selected(absl::Span<const uint8_t> mask, int t) { return mask.empty() || (t < static_cast<int>(mask.size()) && mask[t]); }

// Solves the symmetric positive definite system a x = b (n x n, row-major)
// by Cholesky; false when it is not positive definite.
bool SolveSpd(std::vector<double> a, std::vector<double> b, int n, std::vector<double>* x) {
  for (int j = 0; j < n; ++j) {
    double diagonal = a[j * n + j];
    for (int k = 0; k < j; ++k) diagonal -= a[j * n + k] * a[j * n + k];
    if (diagonal <= 0) return false;
    a[j * n + j] = std::sqrt(diagonal);
    for (int i = j + 1; i < n; ++i) {
      double value = a[i * n + j];
      for (int k = 0; k < j; ++k) value -= a[i * n + k] * a[j * n + k];
      a[i * n + j] = value / a[j * n + j];
    }
  }
  for (int i = 0; i < n; ++i) {  // L y = b
    for (int k = 0; k < i; ++k) b[i] -= a[i * n + k] * b[k];
    b[i] /= a[i * n + i];
  }
  for (int i = n - 1; i >= 0; --i) {  // L^T x = y
    for (int k = i + 1; k < n; ++k) b[i] -= a[k * n + i] * b[k];
    b[i] /= a[i * n + i];
  }
  *x = std::move(b);
  return true;
}

// The read-out's regressors of frame t: expressions, jaw opening, 1.
void Regressors(const motion::MotionClip& clip, const std::vector<float>& jaw, int t, double* row) {
  const float* expressions = clip.expressions.data() + static_cast<size_t>(t) * motion::kNumExpressions;
  for (int e = 0; e < motion::kNumExpressions; ++e) row[e] = expressions[e];
  row[motion::kNumExpressions] = jaw[t];
  row[motion::kNumExpressions + 1] = 1.0;
}

}  // namespace

std::vector<float> FrameRms(absl::Span<const float> audio_16k, int frames) {
  std::vector<float> rms(std::max(frames, 0), 0.0f);
  for (int t = 0; t < frames; ++t) {
    const int64_t begin = audio::MotionFrameStartSample(t);
    const int64_t end = std::min<int64_t>(audio::MotionFrameStartSample(t + 1), static_cast<int64_t>(audio_16k.size()));
    if (begin >= end) continue;
    double sum = 0;
    for (int64_t i = begin; i < end; ++i) sum += static_cast<double>(audio_16k[i]) * audio_16k[i];
    // Divided by the frame's full length, so a partial last frame counts
    // its missing samples as silence.
    rms[t] = static_cast<float>(std::sqrt(sum / static_cast<double>(audio::MotionFrameStartSample(t + 1) - begin)));
  }
  return rms;
}

std::vector<float> JawOpening(const motion::MotionClip& clip) {
  std::vector<float> opening(clip.num_frames);
  for (int t = 0; t < clip.num_frames; ++t) {
    const float* jaw = clip.poses.data() + static_cast<size_t>(t) * motion::kPoseDims + motion::kJawOffset;
    opening[t] = std::sqrt(jaw[0] * jaw[0] + jaw[1] * jaw[1] + jaw[2] * jaw[2]);
  }
  return opening;
}

std::optional<double> PearsonR(absl::Span<const float> a, absl::Span<const float> b) {
  const size_t n = std::min(a.size(), b.size());
  if (n < 3) return std::nullopt;
  double mean_a = 0, mean_b = 0;
  for (size_t i = 0; i < n; ++i) {
    mean_a += a[i];
    mean_b += b[i];
  }
  mean_a /= n;
  mean_b /= n;
  double cov = 0, var_a = 0, var_b = 0;
  for (size_t i = 0; i < n; ++i) {
    const double da = a[i] - mean_a, db = b[i] - mean_b;
    cov += da * db;
    var_a += da * da;
    var_b += db * db;
  }
  // Constant up to float rounding counts as constant.
  if (var_a <= 1e-12 * n * std::max(1.0, mean_a * mean_a) || var_b <= 1e-12 * n * std::max(1.0, mean_b * mean_b)) {
    return std::nullopt;
  }
  return cov / std::sqrt(var_a * var_b);
}

absl::StatusOr<MouthReadout> MouthReadout::Fit(const std::vector<const motion::MotionClip*>& clips,
                                               const std::vector<std::vector<float>>& rms) {
  if (clips.size() != rms.size()) {
    return absl::InvalidArgumentError(absl::StrCat("mouth read-out: ", clips.size(), " clips but ", rms.size(),
                                                   " loudness series"));
  }
  constexpr int n = kRegressors;
  std::vector<double> gram(n * n, 0.0), moment(n, 0.0);
  double row[n];
  int64_t frames = 0;
  for (size_t c = 0; c < clips.size(); ++c) {
    const motion::MotionClip& clip = *clips[c];
    if (static_cast<int>(rms[c].size()) != clip.num_frames) {
      return absl::InvalidArgumentError(absl::StrCat("mouth read-out: clip ", c, " has ", clip.num_frames,
                                                     " frames but ", rms[c].size(), " loudness values"));
    }
    const std::vector<float> jaw = JawOpening(clip);
    for (int t = 0; t < clip.num_frames; ++t) {
      Regressors(clip, jaw, t, row);
      for (int i = 0; i < n; ++i) {
        moment[i] += row[i] * rms[c][t];
        for (int j = 0; j < n; ++j) gram[i * n + j] += row[i] * row[j];
      }
    }
    frames += clip.num_frames;
  }
  if (frames < n) {
    return absl::InvalidArgumentError(
        absl::StrCat("mouth read-out: ", frames, " training frames for ", n, " regressors"));
  }
  double mean_diagonal = 0;
  for (int i = 0; i < n; ++i) mean_diagonal += gram[i * n + i] / n;
  // The ridge keeps expressions that never move in the data (zero columns)
  // from making the system singular; it leaves the bias unpenalised.
  for (int i = 0; i + 1 < n; ++i) gram[i * n + i] += 1e-3 * mean_diagonal + 1e-12;
  MouthReadout readout;
  if (!SolveSpd(gram, moment, n, &readout.weights_)) {
    return absl::InvalidArgumentError("mouth read-out: the training frames do not determine the fit");
  }
  return readout;
}

std::vector<float> MouthReadout::Apply(const motion::MotionClip& clip) const {
  std::vector<float> out(clip.num_frames);
  const std::vector<float> jaw = JawOpening(clip);
  double row[kRegressors];
  for (int t = 0; t < clip.num_frames; ++t) {
    Regressors(clip, jaw, t, row);
    double value = 0;
    for (int i = 0; i < kRegressors; ++i) value += weights_[i] * row[i];
    out[t] = static_cast<float>(value);
  }
  return out;
}

std::optional<BeatAlignment> BeatAlignmentGain(absl::Span<const float> positions, int frames,
                                               absl::Span<const float> audio_16k,
                                               absl::Span<const float> mean_velocity,
                                               const BeatConsistencyOptions& options, double min_shift_seconds,
                                               double shift_step_seconds) {
  std::optional<BeatEvents> events = FindBeatEvents(positions, frames, audio_16k, mean_velocity, options);
  if (!events) return std::nullopt;
  const double duration = events->duration_seconds;
  if (duration < 2 * min_shift_seconds || shift_step_seconds <= 0) return std::nullopt;
  BeatAlignment result;
  result.bc = ScoreBeats(*events, events->onsets, options.sigma_seconds);
  double sum = 0;
  int shifts = 0;
  std::vector<double> shifted(events->onsets.size());
  for (double shift = min_shift_seconds; shift <= duration - min_shift_seconds + 1e-9; shift += shift_step_seconds) {
    for (size_t i = 0; i < shifted.size(); ++i) shifted[i] = std::fmod(events->onsets[i] + shift, duration);
    sum += ScoreBeats(*events, shifted, options.sigma_seconds);
    ++shifts;
  }
  result.shifted_bc = sum / shifts;
  result.gain = result.bc - result.shifted_bc;
  return result;
}

double MeanJointSpeed(absl::Span<const float> positions, int frames, absl::Span<const int> joints, int frame_rate_hz,
                      absl::Span<const uint8_t> mask) {
  double sum = 0;
  int64_t count = 0;
  for (int t = 0; t + 1 < frames; ++t) {
    if (!Selected(mask, t)) continue;
    for (int joint : joints) {
      double norm = 0;
      for (int c = 0; c < 3; ++c) {
        const double d = Component(positions, t + 1, joint, c) - Component(positions, t, joint, c);
        norm += d * d;
      }
      sum += std::sqrt(norm) * frame_rate_hz;
      ++count;
    }
  }
  return count > 0 ? sum / count : 0.0;
}

double MeanJointAcceleration(absl::Span<const float> positions, int frames, absl::Span<const int> joints,
                             int frame_rate_hz, absl::Span<const uint8_t> mask) {
  double sum = 0;
  int64_t count = 0;
  const double scale = static_cast<double>(frame_rate_hz) * frame_rate_hz;
  for (int t = 1; t + 1 < frames; ++t) {
    if (!Selected(mask, t)) continue;
    for (int joint : joints) {
      double norm = 0;
      for (int c = 0; c < 3; ++c) {
        const double a = Component(positions, t + 1, joint, c) - 2 * Component(positions, t, joint, c) +
                         Component(positions, t - 1, joint, c);
        norm += a * a;
      }
      sum += std::sqrt(norm) * scale;
      ++count;
    }
  }
  return count > 0 ? sum / count : 0.0;
}

std::optional<double> Jitter(absl::Span<const float> positions, int frames, absl::Span<const int> joints,
                             int frame_rate_hz) {
  const double speed = MeanJointSpeed(positions, frames, joints, frame_rate_hz);
  if (frames < 3 || speed <= 1e-9) return std::nullopt;
  return MeanJointAcceleration(positions, frames, joints, frame_rate_hz) / speed;
}

std::optional<double> WristBandPowerShare(absl::Span<const float> positions, int frames, int frame_rate_hz,
                                          double low_hz, double high_hz) {
  if (frames < kSegmentFrames + 1) return std::nullopt;
  std::vector<double> window(kSegmentFrames);
  for (int n = 0; n < kSegmentFrames; ++n) window[n] = 0.5 * (1 - std::cos(2 * M_PI * n / kSegmentFrames));
  double band = 0, total = 0;
  std::vector<double> velocity(kSegmentFrames);
  for (int start = 0; start + kSegmentFrames + 1 <= frames; start += kSegmentFrames / 2) {
    for (int joint : {kLeftWrist, kRightWrist}) {
      for (int c = 0; c < 3; ++c) {
        double mean = 0;
        for (int n = 0; n < kSegmentFrames; ++n) {
          velocity[n] = Component(positions, start + n + 1, joint, c) - Component(positions, start + n, joint, c);
          mean += velocity[n] / kSegmentFrames;
        }
        for (int n = 0; n < kSegmentFrames; ++n) velocity[n] = (velocity[n] - mean) * window[n];
        for (int k = 1; k <= kSegmentFrames / 2; ++k) {
          double re = 0, im = 0;
          for (int n = 0; n < kSegmentFrames; ++n) {
            const double angle = -2 * M_PI * k * n / kSegmentFrames;
            re += velocity[n] * std::cos(angle);
            im += velocity[n] * std::sin(angle);
          }
          const double power = re * re + im * im;
          const double hz = static_cast<double>(k) * frame_rate_hz / kSegmentFrames;
          total += power;
          if (hz >= low_hz && hz <= high_hz) band += power;
        }
      }
    }
  }
  if (total <= 0) return std::nullopt;
  return band / total;
}

std::vector<uint8_t> LongSilenceFrames(absl::Span<const float> rms, float threshold, int min_run_frames,
                                       int settle_frames) {
  const int n = static_cast<int>(rms.size());
  std::vector<uint8_t> mask(n, 0);
  for (int t = 0; t < n;) {
    if (rms[t] >= threshold) {
      ++t;
      continue;
    }
    int end = t;
    while (end < n && rms[end] < threshold) ++end;
    if (end - t >= min_run_frames) {
      for (int i = t + settle_frames; i < end; ++i) mask[i] = 1;
    }
    t = end;
  }
  return mask;
}

std::vector<uint8_t> SpeechFrames(absl::Span<const float> rms, float threshold) {
  std::vector<uint8_t> mask(rms.size());
  for (size_t t = 0; t < rms.size(); ++t) mask[t] = rms[t] >= threshold ? 1 : 0;
  return mask;
}

std::optional<double> BandAccelerationRatio(absl::Span<const float> positions, int frames,
                                            absl::Span<const int> joints, int frame_rate_hz,
                                            absl::Span<const uint8_t> band, int first, int last) {
  std::vector<uint8_t> in(frames, 0), out(frames, 0);
  int in_count = 0, out_count = 0;
  for (int t = std::max(first, 1); t < std::min(last, frames - 1); ++t) {
    const bool is_band = t < static_cast<int>(band.size()) && band[t];
    (is_band ? in : out)[t] = 1;
    ++(is_band ? in_count : out_count);
  }
  if (in_count == 0 || out_count == 0) return std::nullopt;
  const double outside = MeanJointAcceleration(positions, frames, joints, frame_rate_hz, out);
  if (outside <= 1e-9) return std::nullopt;
  return MeanJointAcceleration(positions, frames, joints, frame_rate_hz, in) / outside;
}

}  // namespace persona::train
