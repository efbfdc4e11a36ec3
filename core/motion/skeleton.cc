#include "core/motion/skeleton.h"

#include <algorithm>

#include "core/motion/rotation.h"

namespace persona::motion {
namespace {

// Hand-authored rest joints (metres; +x left, +y up, +z forward), modelled
// on the SMPL-X neutral template's proportions: pelvis 0.35 m below the
// model origin, floor near y = -1.32, arms in a T-pose. The only place the
// skeleton's geometry lives.
constexpr std::array<float, kNumJoints * 3> kApproximateRestJoints = {
    0.000f,  -0.350f, 0.012f,   // 0 pelvis
    0.060f,  -0.440f, -0.014f,  // 1 left_hip
    -0.060f, -0.440f, -0.014f,  // 2 right_hip
    0.000f,  -0.240f, -0.018f,  // 3 spine1
    0.105f,  -0.820f, -0.005f,  // 4 left_knee
    -0.105f, -0.820f, -0.005f,  // 5 right_knee
    0.000f,  -0.100f, 0.000f,   // 6 spine2
    0.085f,  -1.215f, -0.045f,  // 7 left_ankle
    -0.085f, -1.215f, -0.045f,  // 8 right_ankle
    0.000f,  -0.045f, 0.005f,   // 9 spine3
    0.115f,  -1.270f, 0.075f,   // 10 left_foot
    -0.115f, -1.270f, 0.075f,   // 11 right_foot
    0.000f,  0.170f,  -0.030f,  // 12 neck
    0.075f,  0.080f,  -0.010f,  // 13 left_collar
    -0.075f, 0.080f,  -0.010f,  // 14 right_collar
    0.000f,  0.265f,  0.020f,   // 15 head
    0.170f,  0.115f,  -0.020f,  // 16 left_shoulder
    -0.170f, 0.115f,  -0.020f,  // 17 right_shoulder
    0.430f,  0.095f,  -0.035f,  // 18 left_elbow
    -0.430f, 0.095f,  -0.035f,  // 19 right_elbow
    0.690f,  0.100f,  -0.030f,  // 20 left_wrist
    -0.690f, 0.100f,  -0.030f,  // 21 right_wrist
    0.000f,  0.230f,  0.040f,   // 22 jaw
    0.030f,  0.320f,  0.090f,   // 23 left_eye_smplhf
    -0.030f, 0.320f,  0.090f,   // 24 right_eye_smplhf
    0.785f,  0.090f,  0.025f,   // 25 left_index1
    0.820f,  0.088f,  0.027f,   // 26 left_index2
    0.845f,  0.085f,  0.028f,   // 27 left_index3
    0.790f,  0.092f,  0.000f,   // 28 left_middle1
    0.830f,  0.090f,  0.000f,   // 29 left_middle2
    0.858f,  0.087f,  0.000f,   // 30 left_middle3
    0.770f,  0.085f,  -0.045f,  // 31 left_pinky1
    0.795f,  0.083f,  -0.048f,  // 32 left_pinky2
    0.815f,  0.081f,  -0.050f,  // 33 left_pinky3
    0.782f,  0.090f,  -0.023f,  // 34 left_ring1
    0.818f,  0.088f,  -0.025f,  // 35 left_ring2
    0.843f,  0.085f,  -0.026f,  // 36 left_ring3
    0.720f,  0.080f,  0.035f,   // 37 left_thumb1
    0.745f,  0.070f,  0.058f,   // 38 left_thumb2
    0.770f,  0.065f,  0.075f,   // 39 left_thumb3
    -0.785f, 0.090f,  0.025f,   // 40 right_index1
    -0.820f, 0.088f,  0.027f,   // 41 right_index2
    -0.845f, 0.085f,  0.028f,   // 42 right_index3
    -0.790f, 0.092f,  0.000f,   // 43 right_middle1
    -0.830f, 0.090f,  0.000f,   // 44 right_middle2
    -0.858f, 0.087f,  0.000f,   // 45 right_middle3
    -0.770f, 0.085f,  -0.045f,  // 46 right_pinky1
    -0.795f, 0.083f,  -0.048f,  // 47 right_pinky2
    -0.815f, 0.081f,  -0.050f,  // 48 right_pinky3
    -0.782f, 0.090f,  -0.023f,  // 49 right_ring1
    -0.818f, 0.088f,  -0.025f,  // 50 right_ring2
    -0.843f, 0.085f,  -0.026f,  // 51 right_ring3
    -0.720f, 0.080f,  0.035f,   // 52 right_thumb1
    -0.745f, 0.070f,  0.058f,   // 53 right_thumb2
    -0.770f, 0.065f,  0.075f,   // 54 right_thumb3
};

}  // namespace

const SmplxSkeleton& SmplxSkeleton::Default() {
  static const SmplxSkeleton* const skeleton = new SmplxSkeleton(kApproximateRestJoints);
  return *skeleton;
}

SmplxSkeleton::SmplxSkeleton(const std::array<float, kNumJoints * 3>& rest_joints) : rest_joints_(rest_joints) {
  for (int joint = 0; joint < kNumJoints; ++joint) {
    const int parent = JointParent(joint);
    for (int k = 0; k < 3; ++k) {
      offsets_[3 * joint + k] = rest_joints_[3 * joint + k] - (parent < 0 ? 0.0f : rest_joints_[3 * parent + k]);
    }
  }
}

void SmplxSkeleton::ForwardKinematics(const float* poses165, const double* trans3, float* out) const {
  // Parents precede children in the SMPL-X order, so one pass suffices.
  double global_rotation[kNumJoints][9];
  double position[kNumJoints][3];
  for (int joint = 0; joint < kNumJoints; ++joint) {
    const double aa[3] = {poses165[3 * joint], poses165[3 * joint + 1], poses165[3 * joint + 2]};
    double local[9];
    AxisAngleToMatrix(aa, local);
    const int parent = JointParent(joint);
    const float* offset = &offsets_[3 * joint];
    if (parent < 0) {
      for (int i = 0; i < 9; ++i) global_rotation[joint][i] = local[i];
      for (int k = 0; k < 3; ++k) position[joint][k] = offset[k] + trans3[k];
    } else {
      const double* parent_rotation = global_rotation[parent];
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
          global_rotation[joint][3 * i + j] = parent_rotation[3 * i] * local[j] +
                                              parent_rotation[3 * i + 1] * local[3 + j] +
                                              parent_rotation[3 * i + 2] * local[6 + j];
        }
        position[joint][i] = position[parent][i] + parent_rotation[3 * i] * offset[0] +
                             parent_rotation[3 * i + 1] * offset[1] + parent_rotation[3 * i + 2] * offset[2];
      }
    }
    for (int k = 0; k < 3; ++k) out[3 * joint + k] = static_cast<float>(position[joint][k]);
  }
}

std::vector<float> SmplxSkeleton::ForwardKinematics(const MotionClip& clip) const {
  const size_t frames = static_cast<size_t>(std::max(0, clip.num_frames));
  if (clip.poses.size() < frames * kPoseDims || clip.trans.size() < frames * 3) return {};
  std::vector<float> joints(frames * kNumJoints * 3);
  for (size_t t = 0; t < frames; ++t) {
    ForwardKinematics(&clip.poses[t * kPoseDims], &clip.trans[t * 3], &joints[t * kNumJoints * 3]);
  }
  return joints;
}

}  // namespace persona::motion
