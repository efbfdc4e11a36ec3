#include "core/motion/bvh_export.h"

#include <array>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/motion/rotation.h"
#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

namespace persona::motion {
namespace {

constexpr double kCentimetresPerMetre = 100.0;
constexpr double kPi = 3.14159265358979323846;
constexpr double kDegreesPerRadian = 180.0 / kPi;

using Euler = std::array<double, 3>;  // z, y, x in degrees: R = Rz(z) Ry(y) Rx(x).

// The two Euler triples (z, y, x) of the row-major rotation `m`; at gimbal
// lock (|cos y| ~ 0) x is set to 0 and both triples coincide.
std::array<Euler, 2> ZyxEulerSolutions(const double* m) {
  const double cos_y = std::hypot(m[0], m[3]);
  Euler first;
  if (cos_y > 1e-9) {
    first = {std::atan2(m[3], m[0]), std::atan2(-m[6], cos_y), std::atan2(m[7], m[8])};
  } else {
    first = {std::atan2(-m[1], m[4]), std::atan2(-m[6], cos_y), 0.0};
  }
  for (double& angle : first) angle *= kDegreesPerRadian;
  // (z + 180, 180 - y, x + 180) is the same rotation.
  const Euler second = {first[0] + 180.0, 180.0 - first[1], first[2] + 180.0};
  return {first, second};
}

// `angle` plus the whole turns that bring it nearest `previous`.
double Unwrapped(double angle, double previous) {
  return angle - 360.0 * std::round((angle - previous) / 360.0);
}

// Of the Euler triples for `m`, the one nearest `previous` (after unwrapping).
Euler ContinuousEuler(const double* m, const Euler* previous) {
  std::array<Euler, 2> solutions = ZyxEulerSolutions(m);
  if (previous == nullptr) return solutions[0];
  Euler best{};
  double best_distance = INFINITY;
  for (Euler& candidate : solutions) {
    double distance = 0;
    for (int k = 0; k < 3; ++k) {
      candidate[k] = Unwrapped(candidate[k], (*previous)[k]);
      distance += std::abs(candidate[k] - (*previous)[k]);
    }
    if (distance < best_distance) {
      best_distance = distance;
      best = candidate;
    }
  }
  return best;
}

void AppendOffset(std::string* out, const float* offset_m) {
  absl::StrAppendFormat(out, "OFFSET %.6f %.6f %.6f\n", offset_m[0] * kCentimetresPerMetre,
                        offset_m[1] * kCentimetresPerMetre, offset_m[2] * kCentimetresPerMetre);
}

void AppendJoint(std::string* out, int joint, int depth, const SmplxSkeleton& skeleton,
                 const std::vector<std::vector<int>>& children) {
  const std::string indent(2 * depth, ' ');
  // The root's OFFSET is zero and its position channels give the pelvis's
  // world position: readers differ on whether they add the root's OFFSET
  // to them, and so every reader puts the body at the same height.
  static constexpr float kZero[3] = {0, 0, 0};
  const float* offset = depth == 0 ? kZero : &skeleton.offsets()[3 * joint];
  absl::StrAppend(out, indent, depth == 0 ? "ROOT " : "JOINT ", JointName(joint), "\n", indent, "{\n", indent,
                  "  ");
  AppendOffset(out, offset);
  absl::StrAppend(out, indent, "  CHANNELS ",
                  depth == 0 ? "6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
                             : "3 Zrotation Yrotation Xrotation\n");
  for (int child : children[joint]) AppendJoint(out, child, depth + 1, skeleton, children);
  if (children[joint].empty()) {
    // A leaf's end site continues its bone by half its length, so tools
    // that draw bones to end sites show the joint's direction.
    float end[3] = {0.5f * offset[0], 0.5f * offset[1], 0.5f * offset[2]};
    if (std::hypot(end[0], end[1], end[2]) < 1e-4f) end[2] = 0.01f;
    absl::StrAppend(out, indent, "  End Site\n", indent, "  {\n", indent, "    ");
    AppendOffset(out, end);
    absl::StrAppend(out, indent, "  }\n");
  }
  absl::StrAppend(out, indent, "}\n");
}

}  // namespace

absl::StatusOr<std::string> MotionClipToBvh(const MotionClip& clip, const SmplxSkeleton& skeleton) {
  PERSONA_RETURN_IF_ERROR(clip.Validate("BVH export"));
  std::vector<std::vector<int>> children(kNumJoints);
  for (int joint = 1; joint < kNumJoints; ++joint) children[JointParent(joint)].push_back(joint);

  std::string out = "HIERARCHY\n";
  AppendJoint(&out, 0, 0, skeleton, children);
  absl::StrAppendFormat(&out, "MOTION\nFrames: %d\nFrame Time: %.8f\n", clip.num_frames,
                        1.0 / clip.frame_rate_hz);
  // The channel order of a frame line is the hierarchy's depth-first order.
  std::vector<int> file_order;
  std::vector<int> stack = {0};
  while (!stack.empty()) {
    const int joint = stack.back();
    stack.pop_back();
    file_order.push_back(joint);
    for (auto it = children[joint].rbegin(); it != children[joint].rend(); ++it) stack.push_back(*it);
  }
  std::vector<Euler> previous(kNumJoints);
  for (int t = 0; t < clip.num_frames; ++t) {
    const double* trans = &clip.trans[3 * static_cast<size_t>(t)];
    const float* pelvis = &skeleton.rest_joints()[0];
    absl::StrAppendFormat(&out, "%.6f %.6f %.6f", (pelvis[0] + trans[0]) * kCentimetresPerMetre,
                          (pelvis[1] + trans[1]) * kCentimetresPerMetre, (pelvis[2] + trans[2]) * kCentimetresPerMetre);
    for (int joint : file_order) {
      const float* pose = &clip.poses[static_cast<size_t>(t) * kPoseDims + 3 * joint];
      const double axis_angle[3] = {pose[0], pose[1], pose[2]};
      double matrix[9];
      AxisAngleToMatrix(axis_angle, matrix);
      const Euler euler = ContinuousEuler(matrix, t == 0 ? nullptr : &previous[joint]);
      previous[joint] = euler;
      absl::StrAppendFormat(&out, " %.6f %.6f %.6f", euler[0], euler[1], euler[2]);
    }
    out += '\n';
  }
  return out;
}

absl::Status WriteBvh(const std::string& path, const MotionClip& clip, const SmplxSkeleton& skeleton) {
  PERSONA_ASSIGN_OR_RETURN(std::string text, MotionClipToBvh(clip, skeleton));
  return WriteStringToFile(path, text);
}

}  // namespace persona::motion
