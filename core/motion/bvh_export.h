// BVH export of a MotionClip on the SMPL-X skeleton, for animation tools
// (Blender, MotionBuilder, Unity, Maya) that read mocap but not SMPL-X npz.
//
// The hierarchy is the 55-joint SMPL-X tree with SMPL-X's joint names, its
// bone offsets from `skeleton` (the project's approximate adult: the betas
// are not applied, see skeleton.h), in CENTIMETRES (the unit of most mocap
// BVH, BEAT's and ZEGGS' included; import with scale 0.01 for metres), y up,
// z forward. The root (pelvis) has a zero OFFSET and six channels, its world
// position (rest height plus the clip's trans) then Zrotation Yrotation
// Xrotation; every other joint the three rotations in that order
// (R = Rz Ry Rx, degrees). Leaves end in an End Site.
// Every modelled joint is written, fingers, jaw and eyes included; the 100
// FLAME expressions have no skeleton and are not (the npz keeps them).
// Euler angles are unwrapped frame to frame, so interpolating players never
// spin a joint the long way round. Pure functions; thread-safe.
#ifndef PERSONA_CORE_MOTION_BVH_EXPORT_H_
#define PERSONA_CORE_MOTION_BVH_EXPORT_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/motion/motion_clip.h"
#include "core/motion/skeleton.h"

namespace persona::motion {

// The clip as BVH text (one frame per line, Frame Time 1 / frame_rate_hz).
// INVALID_ARGUMENT when the clip does not validate.
absl::StatusOr<std::string> MotionClipToBvh(const MotionClip& clip,
                                            const SmplxSkeleton& skeleton = SmplxSkeleton::Default());

// MotionClipToBvh, written to `path` (atomically).
absl::Status WriteBvh(const std::string& path, const MotionClip& clip,
                      const SmplxSkeleton& skeleton = SmplxSkeleton::Default());

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_BVH_EXPORT_H_
