// Forward kinematics on the 55-joint SMPL-X tree, for metrics (beat
// consistency, diversity), previews and BVH export.
//
// APPROXIMATE: the licensed SMPL-X model file (SMPLX_NEUTRAL_2020.npz),
// whose J_regressor gives the true rest joints for given betas, is not
// available. The rest pose here is authored by hand for an average adult
// (about 1.70 m tall) in SMPL-X's frame (metres, +y up, +z forward, +x the
// body's left) and ignores betas; one table in skeleton.cc holds it. Joint
// positions are plausible to a few centimetres, good for velocities and
// relative metrics, not for comparing absolute positions with SMPL-X output.
#ifndef PERSONA_CORE_MOTION_SKELETON_H_
#define PERSONA_CORE_MOTION_SKELETON_H_

#include <array>
#include <vector>

#include "core/motion/motion_clip.h"
#include "core/motion/smplx_layout.h"

namespace persona::motion {

// The 55-joint tree with rest offsets and its forward kinematics.
// Immutable after construction: thread-safe.
class SmplxSkeleton {
 public:
  // The built-in approximate adult skeleton.
  static const SmplxSkeleton& Default();

  // A skeleton with the given rest joint positions (55 x 3, metres).
  explicit SmplxSkeleton(const std::array<float, kNumJoints * 3>& rest_joints);

  // Joint positions (55 x 3, metres) for one frame: the pelvis at its rest
  // position plus `trans3`, each joint rotated by the accumulated rotations
  // of its ancestors, as SMPL-X's LBS places joints.
  void ForwardKinematics(const float* poses165, const double* trans3, float* joint_positions_55x3) const;

  // Per-frame joint positions of `clip` (num_frames * 55 * 3).
  std::vector<float> ForwardKinematics(const MotionClip& clip) const;

  // Rest positions (55 x 3) and the bone offsets from each joint's parent
  // (the pelvis's "offset" is its rest position).
  const std::array<float, kNumJoints * 3>& rest_joints() const { return rest_joints_; }
  const std::array<float, kNumJoints * 3>& offsets() const { return offsets_; }

 private:
  std::array<float, kNumJoints * 3> rest_joints_;
  std::array<float, kNumJoints * 3> offsets_;
};

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_SKELETON_H_
