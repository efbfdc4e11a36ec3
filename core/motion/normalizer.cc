#include "core/motion/normalizer.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/npy.h"
#include "core/util/status_macros.h"

namespace persona::motion {
namespace {

constexpr int kStatsRot6dDims = kNumJoints * kRot6dDims;  // 330

template <typename T>
absl::Status CheckStats(absl::string_view what, absl::Span<const T> values, size_t expected, bool is_std) {
  if (values.size() != expected) {
    return absl::InvalidArgumentError(
        absl::StrCat("normalizer: ", what, " has ", values.size(), " values, expected ", expected));
  }
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i]) || (is_std && values[i] < 0)) {
      return absl::InvalidArgumentError(absl::StrCat("normalizer: ", what, "[", i, "] = ", values[i],
                                                     is_std ? " is not a finite non-negative std" : " is not finite"));
    }
  }
  return absl::OkStatus();
}

template <typename T>
absl::StatusOr<std::vector<T>> LoadStats(const std::string& dir, const std::string& file, size_t expected) {
  const std::string path = absl::StrCat(dir, "/", file);
  PERSONA_ASSIGN_OR_RETURN(NpyArray array, ReadNpyFile(path));
  if (array.shape != std::vector<int64_t>{static_cast<int64_t>(expected)}) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": has shape ", array.ShapeString(), ", expected (", expected, ",)"));
  }
  absl::StatusOr<std::vector<T>> values;
  if constexpr (std::is_same_v<T, float>) {
    values = array.ToFloats();
  } else {
    values = array.ToDoubles();
  }
  if (!values.ok()) return Annotate(values.status(), path);
  return values;
}

// Frames actually present (a sequence whose values are short is not read past).
int StoredFrames(const FeatureSequence& features) {
  return std::min<int>(features.num_frames, static_cast<int>(features.values.size() / kFrameFeatureDims));
}

}  // namespace

Normalizer::Normalizer(std::vector<float> mean, std::vector<float> std)
    : mean_(std::move(mean)), std_(std::move(std)) {
  for (float& s : std_) s = std::max(s, kMinStd);
}

absl::StatusOr<Normalizer> Normalizer::FromBeat2Stats(absl::Span<const float> rot6d_mean330,
                                                      absl::Span<const float> rot6d_std330,
                                                      absl::Span<const double> trans_mean3,
                                                      absl::Span<const double> trans_std3) {
  PERSONA_RETURN_IF_ERROR(CheckStats("rot6d mean", rot6d_mean330, kStatsRot6dDims, false));
  PERSONA_RETURN_IF_ERROR(CheckStats("rot6d std", rot6d_std330, kStatsRot6dDims, true));
  PERSONA_RETURN_IF_ERROR(CheckStats("trans mean", trans_mean3, 3, false));
  PERSONA_RETURN_IF_ERROR(CheckStats("trans std", trans_std3, 3, true));
  std::vector<float> mean(kFrameFeatureDims, 0.0f);
  std::vector<float> std(kFrameFeatureDims, 1.0f);
  for (int joint = 0; joint < kNumJoints; ++joint) {
    const int offset = JointFeatureOffset(joint);
    if (offset < 0) continue;
    for (int k = 0; k < kRot6dDims; ++k) {
      mean[offset + k] = rot6d_mean330[kRot6dDims * joint + k];
      std[offset + k] = rot6d_std330[kRot6dDims * joint + k];
    }
  }
  for (int k = 0; k < 3; ++k) {
    mean[kTranslationFeatureOffset + k] = static_cast<float>(trans_mean3[k]);
    std[kTranslationFeatureOffset + k] = static_cast<float>(trans_std3[k]);
  }
  return Normalizer(std::move(mean), std::move(std));
}

absl::StatusOr<Normalizer> Normalizer::LoadBeat2StatsDir(const std::string& dir) {
  PERSONA_ASSIGN_OR_RETURN(auto rot6d_mean, LoadStats<float>(dir, "beatx_2_330_mean.npy", kStatsRot6dDims));
  PERSONA_ASSIGN_OR_RETURN(auto rot6d_std, LoadStats<float>(dir, "beatx_2_330_std.npy", kStatsRot6dDims));
  PERSONA_ASSIGN_OR_RETURN(auto trans_mean, LoadStats<double>(dir, "beatx_2_trans_mean.npy", 3));
  PERSONA_ASSIGN_OR_RETURN(auto trans_std, LoadStats<double>(dir, "beatx_2_trans_std.npy", 3));
  absl::StatusOr<Normalizer> normalizer = FromBeat2Stats(rot6d_mean, rot6d_std, trans_mean, trans_std);
  if (!normalizer.ok()) return Annotate(normalizer.status(), dir);
  return normalizer;
}

absl::StatusOr<Normalizer> Normalizer::FromMeanStd(absl::Span<const float> mean421,
                                                   absl::Span<const float> std421) {
  PERSONA_RETURN_IF_ERROR(CheckStats("mean", mean421, kFrameFeatureDims, false));
  PERSONA_RETURN_IF_ERROR(CheckStats("std", std421, kFrameFeatureDims, true));
  return Normalizer(std::vector<float>(mean421.begin(), mean421.end()),
                    std::vector<float>(std421.begin(), std421.end()));
}

Normalizer Normalizer::Identity() {
  return Normalizer(std::vector<float>(kFrameFeatureDims, 0.0f), std::vector<float>(kFrameFeatureDims, 1.0f));
}

// Both directions compute in double and round once, so Denormalize(Normalize(x))
// differs from x only by that rounding (relative 6e-8 of |x - mean|).
void Normalizer::NormalizeFrame(float* frame) const {
  for (int i = 0; i < kFrameFeatureDims; ++i) {
    frame[i] = static_cast<float>((static_cast<double>(frame[i]) - mean_[i]) / std_[i]);
  }
}

void Normalizer::DenormalizeFrame(float* frame) const {
  for (int i = 0; i < kFrameFeatureDims; ++i) {
    frame[i] = static_cast<float>(static_cast<double>(frame[i]) * std_[i] + mean_[i]);
  }
}

void Normalizer::Normalize(FeatureSequence* features) const {
  for (int t = 0; t < StoredFrames(*features); ++t) NormalizeFrame(features->Frame(t));
}

void Normalizer::Denormalize(FeatureSequence* features) const {
  for (int t = 0; t < StoredFrames(*features); ++t) DenormalizeFrame(features->Frame(t));
}

}  // namespace persona::motion
