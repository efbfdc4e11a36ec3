// Per-dimension z-normalisation of the 421-d frame features with
// GestureLSM's BEAT2 statistics (mean_std/beatx_2_330_{mean,std}.npy for
// the rot6d of the 55 joints, beatx_2_trans_{mean,std}.npy for the three
// translation features). Expressions are not normalised (mean 0, std 1), as
// in GestureLSM.
//
// A standard deviation below kMinStd is raised to kMinStd so a constant
// dimension cannot divide by zero; the real statistics (smallest std
// 1.5e-5, the jaw's R00) are all above it and are used unchanged. Normalize
// and Denormalize use the same clamped values, so they are inverses.
#ifndef PERSONA_CORE_MOTION_NORMALIZER_H_
#define PERSONA_CORE_MOTION_NORMALIZER_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/motion/body_parts.h"

namespace persona::motion {

// Per-dimension mean/std for the 421-d frame features. Immutable after
// construction: thread-safe. Copyable (the model stores mean()/std() in
// its checkpoint and rebuilds one with FromMeanStd).
class Normalizer {
 public:
  static constexpr float kMinStd = 1e-5f;

  // Builds the 421-d statistics from GestureLSM's: rot6d dims of joint j
  // take dims 6j..6j+5 of the 330-d stats, lower's [dx, y, dz] take the
  // trans stats. INVALID_ARGUMENT for wrong sizes, non-finite values or a
  // negative std.
  static absl::StatusOr<Normalizer> FromBeat2Stats(absl::Span<const float> rot6d_mean330,
                                                   absl::Span<const float> rot6d_std330,
                                                   absl::Span<const double> trans_mean3,
                                                   absl::Span<const double> trans_std3);
  // Reads beatx_2_330_{mean,std}.npy and beatx_2_trans_{mean,std}.npy from
  // `dir`. Errors name the file.
  static absl::StatusOr<Normalizer> LoadBeat2StatsDir(const std::string& dir);
  // Statistics already in the 421-d layout (as a checkpoint stores them).
  static absl::StatusOr<Normalizer> FromMeanStd(absl::Span<const float> mean421,
                                                absl::Span<const float> std421);
  // Mean 0, std 1 everywhere: Normalize is the identity.
  static Normalizer Identity();

  // x -> (x - mean) / std per dimension, in place.
  void Normalize(FeatureSequence* features) const;
  void NormalizeFrame(float* frame) const;
  // x -> x * std + mean, in place; inverse of Normalize.
  void Denormalize(FeatureSequence* features) const;
  void DenormalizeFrame(float* frame) const;

  // kFrameFeatureDims values each; std is after the kMinStd clamp.
  absl::Span<const float> mean() const { return mean_; }
  absl::Span<const float> std() const { return std_; }

 private:
  Normalizer(std::vector<float> mean, std::vector<float> std);

  std::vector<float> mean_;
  std::vector<float> std_;
};

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_NORMALIZER_H_
