#include "core/motion/motion_clip.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "core/util/log.h"
#include "core/util/npy.h"
#include "core/util/status_macros.h"

namespace persona::motion {
namespace {

template <typename T>
absl::Status CheckArray(absl::string_view name, absl::string_view key, const std::vector<T>& values,
                        size_t expected_size, int row_size) {
  if (values.size() != expected_size) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": '", key, "' has ", values.size(), " values, expected ", expected_size));
  }
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": '", key, "' holds ", values[i], " at frame ",
                                                     i / row_size, ", dim ", i % row_size));
    }
  }
  return absl::OkStatus();
}

// The float values of `array` with shape (num_frames, dims), or (dims,)
// when num_frames < 0.
template <typename T>
absl::StatusOr<std::vector<T>> NumericArray(absl::string_view name, absl::string_view key,
                                            const NpyArray& array, int64_t num_frames, int64_t dims) {
  if constexpr (std::is_same_v<T, float>) {
    return FloatValuesOfShape(array, name, key, num_frames, dims);
  } else {
    return DoubleValuesOfShape(array, name, key, num_frames, dims);
  }
}

absl::StatusOr<std::string> StringScalar(absl::string_view name, absl::string_view key, const NpyArray& array) {
  absl::StatusOr<std::string> text = array.ToString();
  if (!text.ok()) return Annotate(text.status(), absl::StrCat(name, ": '", key, "'"));
  return text;
}

}  // namespace

absl::Status MotionClip::Validate(absl::string_view name) const {
  if (num_frames < 0) return absl::InvalidArgumentError(absl::StrCat(name, ": negative frame count"));
  const size_t frames = static_cast<size_t>(num_frames);
  PERSONA_RETURN_IF_ERROR(CheckArray(name, "poses", poses, frames * kPoseDims, kPoseDims));
  PERSONA_RETURN_IF_ERROR(
      CheckArray(name, "expressions", expressions, frames * kNumExpressions, kNumExpressions));
  PERSONA_RETURN_IF_ERROR(CheckArray(name, "trans", trans, frames * 3, 3));
  if (betas.size() > static_cast<size_t>(kNumBetas)) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": 'betas' has ", betas.size(), " values, at most ", kNumBetas, " allowed"));
  }
  PERSONA_RETURN_IF_ERROR(CheckArray(name, "betas", betas, betas.size(), std::max<int>(1, betas.size())));
  if (frame_rate_hz <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": frame rate ", frame_rate_hz, " is not positive"));
  }
  return absl::OkStatus();
}

NpzLimits Beat2NpzLimitsForFrames(int64_t max_frames) {
  NpzLimits limits;
  constexpr uint64_t kValuesPerFrame = kPoseDims + kNumExpressions + 3;
  constexpr uint64_t kFixedBytes = uint64_t{1} << 20;  // betas, gender, model, rate, headers
  limits.max_total_bytes = static_cast<uint64_t>(std::max<int64_t>(max_frames, 0)) * kValuesPerFrame * 8 + kFixedBytes;
  return limits;
}

absl::StatusOr<MotionClip> ReadBeat2NpzBytes(absl::string_view bytes, absl::string_view name,
                                             const NpzLimits& limits) {
  PERSONA_ASSIGN_OR_RETURN(NpzContents npz, ReadNpzBytes(bytes, name, limits));
  MotionClip clip;
  auto poses = npz.find("poses");
  if (poses == npz.end()) return absl::InvalidArgumentError(absl::StrCat(name, ": no 'poses' array"));
  if (poses->second.shape.size() != 2 || poses->second.shape[1] != kPoseDims ||
      poses->second.shape[0] > (int64_t{1} << 30)) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": 'poses' has shape ", poses->second.ShapeString(), ", expected (T,", kPoseDims, ")"));
  }
  clip.num_frames = static_cast<int>(poses->second.shape[0]);
  PERSONA_ASSIGN_OR_RETURN(clip.poses,
                           NumericArray<float>(name, "poses", poses->second, clip.num_frames, kPoseDims));

  if (auto it = npz.find("expressions"); it != npz.end()) {
    PERSONA_ASSIGN_OR_RETURN(clip.expressions, NumericArray<float>(name, "expressions", it->second,
                                                                   clip.num_frames, kNumExpressions));
  } else {
    PERSONA_LOG(Warning) << "motion file has no 'expressions'; using zeros" << LogField("file", name);
    clip.expressions.assign(static_cast<size_t>(clip.num_frames) * kNumExpressions, 0.0f);
  }
  if (auto it = npz.find("trans"); it != npz.end()) {
    PERSONA_ASSIGN_OR_RETURN(clip.trans, NumericArray<double>(name, "trans", it->second, clip.num_frames, 3));
  } else {
    PERSONA_LOG(Warning) << "motion file has no 'trans'; using zeros" << LogField("file", name);
    clip.trans.assign(static_cast<size_t>(clip.num_frames) * 3, 0.0);
  }
  if (auto it = npz.find("betas"); it != npz.end()) {
    const NpyArray& betas = it->second;
    // Some exporters keep betas as (1, B).
    const bool row = betas.shape.size() == 2 && betas.shape[0] == 1;
    if (!(betas.shape.size() == 1 || row) || betas.shape.back() > kNumBetas) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": 'betas' has shape ", betas.ShapeString(),
                                                     ", expected (B,) with B <= ", kNumBetas));
    }
    PERSONA_ASSIGN_OR_RETURN(clip.betas,
                             NumericArray<float>(name, "betas", betas, row ? 1 : -1, betas.shape.back()));
  } else {
    PERSONA_LOG(Warning) << "motion file has no 'betas'; using zeros" << LogField("file", name);
    clip.betas.assign(kNumBetas, 0.0f);
  }
  if (auto it = npz.find("model"); it != npz.end()) {
    PERSONA_ASSIGN_OR_RETURN(clip.model, StringScalar(name, "model", it->second));
  }
  if (auto it = npz.find("gender"); it != npz.end()) {
    PERSONA_ASSIGN_OR_RETURN(clip.gender, StringScalar(name, "gender", it->second));
  }
  // BEAT2 says mocap_frame_rate; AMASS says mocap_framerate (and float).
  for (const char* key : {"mocap_frame_rate", "mocap_framerate"}) {
    auto it = npz.find(key);
    if (it == npz.end()) continue;
    absl::StatusOr<std::vector<double>> rate = it->second.ToDoubles();
    if (!rate.ok() || rate->size() != 1 || !(rate->front() >= 1 && rate->front() <= 100000) ||
        rate->front() != std::round(rate->front())) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": '", key, "' is not a positive integer scalar (dtype ", it->second.DtypeString(),
                       ", shape ", it->second.ShapeString(), ")"));
    }
    clip.frame_rate_hz = static_cast<int>(rate->front());
    break;
  }
  PERSONA_RETURN_IF_ERROR(clip.Validate(name));
  return clip;
}

absl::StatusOr<MotionClip> ReadBeat2Npz(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  return ReadBeat2NpzBytes(bytes, path);
}

absl::StatusOr<std::string> WriteBeat2NpzBytes(const MotionClip& clip) {
  PERSONA_RETURN_IF_ERROR(clip.Validate("motion clip"));
  Beat2NpzBuilder builder;
  for (int t = 0; t < clip.num_frames; ++t) {
    builder.AddFrame(clip.poses.data() + static_cast<size_t>(t) * kPoseDims,
                     clip.expressions.data() + static_cast<size_t>(t) * kNumExpressions,
                     clip.trans.data() + static_cast<size_t>(t) * 3);
  }
  PERSONA_ASSIGN_OR_RETURN(NpzContents npz, builder.Finish(clip.betas, clip.model, clip.gender, clip.frame_rate_hz));
  return WriteNpzBytes(npz);
}

namespace {

template <typename T, typename From>
void AppendAs(const From* values, int count, bool* finite, std::string* out) {
  for (int i = 0; i < count; ++i) {
    const T value = static_cast<T>(values[i]);
    *finite = *finite && std::isfinite(value);
    out->append(reinterpret_cast<const char*>(&value), sizeof(value));
  }
}

}  // namespace

template <typename Trans>
void Beat2NpzBuilder::Add(const float* poses165, const float* expressions100, const Trans* trans3) {
  AppendAs<float>(poses165, kPoseDims, &finite_, &poses_);
  AppendAs<double>(expressions100, kNumExpressions, &finite_, &expressions_);
  AppendAs<double>(trans3, 3, &finite_, &trans_);
  ++num_frames_;
}

void Beat2NpzBuilder::AddFrame(const float* poses165, const float* expressions100, const float* trans3) {
  Add(poses165, expressions100, trans3);
}

void Beat2NpzBuilder::AddFrame(const float* poses165, const float* expressions100, const double* trans3) {
  Add(poses165, expressions100, trans3);
}

void Beat2NpzBuilder::Reserve(int64_t frames) {
  if (frames <= 0) return;
  poses_.reserve(static_cast<size_t>(frames) * kPoseDims * sizeof(float));
  expressions_.reserve(static_cast<size_t>(frames) * kNumExpressions * sizeof(double));
  trans_.reserve(static_cast<size_t>(frames) * 3 * sizeof(double));
}

absl::StatusOr<NpzContents> Beat2NpzBuilder::Finish(absl::Span<const float> betas, const std::string& model,
                                                     const std::string& gender, int frame_rate_hz) {
  if (!finite_) return absl::InvalidArgumentError("motion npz: NaN or Inf in a frame");
  if (betas.size() > static_cast<size_t>(kNumBetas)) {
    return absl::InvalidArgumentError(absl::StrCat("motion npz: ", betas.size(), " betas (at most ", kNumBetas, ")"));
  }
  const int64_t frames = std::exchange(num_frames_, 0);
  auto array = [](NpyDtype dtype, std::vector<int64_t> shape, std::string* data) {
    NpyArray out;
    out.dtype = dtype;
    out.shape = std::move(shape);
    out.data = std::exchange(*data, std::string());
    return out;
  };
  NpzContents npz;
  npz["betas"] = NpyArray::FromFloats({static_cast<int64_t>(betas.size())}, betas);
  npz["poses"] = array(NpyDtype::kFloat32, {frames, kPoseDims}, &poses_);
  npz["expressions"] = array(NpyDtype::kFloat64, {frames, kNumExpressions}, &expressions_);
  npz["trans"] = array(NpyDtype::kFloat64, {frames, 3}, &trans_);
  npz["model"] = NpyArray::FromString(model);
  npz["gender"] = NpyArray::FromString(gender);
  npz["mocap_frame_rate"] = NpyArray::FromInt32({}, absl::MakeConstSpan(&frame_rate_hz, 1));
  finite_ = true;
  return npz;
}

absl::Status WriteBeat2Npz(const std::string& path, const MotionClip& clip) {
  absl::StatusOr<std::string> bytes = WriteBeat2NpzBytes(clip);
  if (!bytes.ok()) return Annotate(bytes.status(), path);
  return WriteStringToFile(path, *bytes);
}

MotionClip ZeroMotionClip(int num_frames) {
  MotionClip clip;
  clip.num_frames = std::max(0, num_frames);
  clip.poses.assign(static_cast<size_t>(clip.num_frames) * kPoseDims, 0.0f);
  clip.expressions.assign(static_cast<size_t>(clip.num_frames) * kNumExpressions, 0.0f);
  clip.trans.assign(static_cast<size_t>(clip.num_frames) * 3, 0.0);
  clip.betas.assign(kNumBetas, 0.0f);
  return clip;
}

MotionClip SliceMotionClip(const MotionClip& clip, int begin, int end) {
  begin = std::clamp(begin, 0, clip.num_frames);
  end = std::clamp(end, begin, clip.num_frames);
  MotionClip out;
  out.num_frames = end - begin;
  out.betas = clip.betas;
  out.model = clip.model;
  out.gender = clip.gender;
  out.frame_rate_hz = clip.frame_rate_hz;
  auto slice = [&](const auto& values, int dims) {
    using Vector = std::decay_t<decltype(values)>;
    return Vector(values.begin() + static_cast<ptrdiff_t>(begin) * dims,
                  values.begin() + static_cast<ptrdiff_t>(end) * dims);
  };
  out.poses = slice(clip.poses, kPoseDims);
  out.expressions = slice(clip.expressions, kNumExpressions);
  out.trans = slice(clip.trans, 3);
  return out;
}

std::array<bool, kNumBodyParts> CapturedParts(const MotionClip& clip) {
  std::array<bool, kNumBodyParts> captured{};
  for (BodyPart part : kAllBodyParts) {
    bool& moved = captured[static_cast<int>(part)];
    for (int t = 0; t < clip.num_frames && !moved; ++t) {
      for (int joint : PartJoints(part)) {
        const float* rotation = clip.poses.data() + static_cast<size_t>(t) * kPoseDims + 3 * joint;
        moved = moved || rotation[0] != 0 || rotation[1] != 0 || rotation[2] != 0;
      }
    }
  }
  bool& face = captured[static_cast<int>(BodyPart::kFace)];
  for (size_t i = 0; i < clip.expressions.size() && !face; ++i) face = clip.expressions[i] != 0;
  return captured;
}

}  // namespace persona::motion
