#include "core/data/talkshow.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/motion/rotation.h"
#include "core/util/file_io.h"
#include "core/util/npy.h"
#include "core/util/status_macros.h"

namespace persona::data {
namespace {

constexpr int kTalkShowBodyDims = 63;  // The 21 SMPL-X body joints.
constexpr int kTalkShowHandDims = 12;  // MANO PCA coefficients per hand.

// Camera space (y down, z away) to BEAT2's (y up, facing +z): a half turn
// about x, diag(1, -1, -1).
constexpr double kCameraToBeat2[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1};

absl::StatusOr<const NpyArray*> Find(const NpzContents& npz, absl::string_view name, const char* key) {
  auto it = npz.find(key);
  if (it == npz.end()) return absl::InvalidArgumentError(absl::StrCat(name, ": no '", key, "' array"));
  return &it->second;
}

absl::StatusOr<std::vector<float>> FramesOf(const NpzContents& npz, absl::string_view name, const char* key,
                                            int64_t frames, int64_t dims) {
  PERSONA_ASSIGN_OR_RETURN(const NpyArray* array, Find(npz, name, key));
  return FloatValuesOfShape(*array, name, key, frames, dims);
}

absl::StatusOr<std::vector<double>> DoubleFramesOf(const NpzContents& npz, absl::string_view name, const char* key,
                                                   int64_t frames, int64_t dims) {
  PERSONA_ASSIGN_OR_RETURN(const NpyArray* array, Find(npz, name, key));
  return DoubleValuesOfShape(*array, name, key, frames, dims);
}

}  // namespace

absl::StatusOr<ImportedMotion> ReadTalkShowNpzBytes(absl::string_view bytes, absl::string_view name,
                                                    double first_frame_height_m) {
  using namespace motion;  // NOLINT: the SMPL-X layout constants.
  PERSONA_ASSIGN_OR_RETURN(NpzContents npz, ReadNpzBytes(bytes, name));
  PERSONA_ASSIGN_OR_RETURN(const NpyArray* orient, Find(npz, name, "global_orient"));
  if (orient->shape.size() != 2 || orient->shape[1] != 3 || orient->shape[0] > (int64_t{1} << 30)) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": 'global_orient' has shape ", orient->ShapeString(), ", expected (T,3)"));
  }
  const int64_t frames = orient->shape[0];
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> root, FloatValuesOfShape(*orient, name, "global_orient", frames, 3));
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> body, FramesOf(npz, name, "body_pose_axis", frames, kTalkShowBodyDims));
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> jaw, FramesOf(npz, name, "jaw_pose", frames, 3));
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> left_eye, FramesOf(npz, name, "leye_pose", frames, 3));
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> right_eye, FramesOf(npz, name, "reye_pose", frames, 3));
  // Read only to check the file: without the MANO basis they say nothing.
  PERSONA_RETURN_IF_ERROR(FramesOf(npz, name, "left_hand_pose", frames, kTalkShowHandDims).status());
  PERSONA_RETURN_IF_ERROR(FramesOf(npz, name, "right_hand_pose", frames, kTalkShowHandDims).status());
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> expression, FramesOf(npz, name, "expression", frames, kNumExpressions));
  PERSONA_ASSIGN_OR_RETURN(std::vector<double> transl, DoubleFramesOf(npz, name, "transl", frames, 3));
  std::vector<double> camera(3, 0.0);
  if (auto it = npz.find("camera_transl"); it != npz.end()) {
    PERSONA_ASSIGN_OR_RETURN(camera, DoubleValuesOfShape(it->second, name, "camera_transl", -1, 3));
  }
  PERSONA_ASSIGN_OR_RETURN(const NpyArray* betas_array, Find(npz, name, "betas"));
  if (betas_array->shape.size() != 1 || betas_array->shape[0] > kNumBetas) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": 'betas' has shape ", betas_array->ShapeString(),
                                                   ", expected (B,) with B <= ", kNumBetas));
  }
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> betas,
                           FloatValuesOfShape(*betas_array, name, "betas", -1, betas_array->shape[0]));

  ImportedMotion imported;
  imported.part_known[static_cast<int>(BodyPart::kHands)] = false;
  MotionClip& clip = imported.clip = ZeroMotionClip(static_cast<int>(frames));
  clip.betas = std::move(betas);
  clip.expressions = std::move(expression);
  double origin[3] = {0, 0, 0};
  for (int64_t t = 0; t < frames; ++t) {
    float* pose = clip.poses.data() + t * kPoseDims;
    // The root: R_beat2 = C R_camera.
    double axis_angle[3] = {root[t * 3], root[t * 3 + 1], root[t * 3 + 2]}, rotation[9], turned[9];
    AxisAngleToMatrix(axis_angle, rotation);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        turned[i * 3 + j] = 0;
        for (int k = 0; k < 3; ++k) turned[i * 3 + j] += kCameraToBeat2[i * 3 + k] * rotation[k * 3 + j];
      }
    }
    MatrixToAxisAngle(turned, axis_angle);
    for (int i = 0; i < 3; ++i) pose[kGlobalOrientOffset + i] = static_cast<float>(axis_angle[i]);
    std::copy_n(body.data() + t * kTalkShowBodyDims, kTalkShowBodyDims, pose + kBodyPoseOffset);
    std::copy_n(jaw.data() + t * 3, 3, pose + kJawOffset);
    std::copy_n(left_eye.data() + t * 3, 3, pose + kLeftEyeOffset);
    std::copy_n(right_eye.data() + t * 3, 3, pose + kRightEyeOffset);
    // The translation, turned likewise.
    double position[3];
    for (int i = 0; i < 3; ++i) {
      position[i] = 0;
      for (int k = 0; k < 3; ++k) position[i] += kCameraToBeat2[i * 3 + k] * (transl[t * 3 + k] + camera[k]);
    }
    if (t == 0) std::copy_n(position, 3, origin);
    clip.trans[t * 3] = position[0] - origin[0];
    clip.trans[t * 3 + 1] = position[1] - origin[1] + first_frame_height_m;
    clip.trans[t * 3 + 2] = position[2] - origin[2];
  }
  PERSONA_RETURN_IF_ERROR(clip.Validate(name));
  return imported;
}

absl::StatusOr<ImportedMotion> ReadTalkShowNpz(const std::string& path, double first_frame_height_m) {
  PERSONA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  return ReadTalkShowNpzBytes(bytes, path, first_frame_height_m);
}

}  // namespace persona::data
