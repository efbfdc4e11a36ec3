// glTF 2.0 binary (.glb) export of a MotionClip: a skinned SMPL-X skeleton
// with one animation, for three.js, Blender, Unity and other glTF loaders.
//
// Nodes 0..54 are the SMPL-X joints (SMPL-X names, the tree of
// smplx_layout.h), each translated from its parent by the bone offset of
// `skeleton` (the project's approximate adult, betas not applied; metres,
// +y up, +z forward, which is glTF's own frame). Node 55 carries the mesh: a
// thin octahedron along every bone, skinned rigidly to the bone's parent
// joint, so the skeleton is visible in any viewer. The skin's inverse bind
// matrices are those of the rest pose (all joint rotations identity). The
// animation "motion" has one LINEAR sampler per joint rotation (unit
// quaternions x, y, z, w, kept in one hemisphere frame to frame) and one for
// the pelvis translation (rest position plus the clip's trans), keyed at
// frame / frame_rate_hz. Every modelled joint is animated, fingers, jaw and
// eyes included; the FLAME expressions have no mesh here and are not
// written. Pure functions; thread-safe.
#ifndef PERSONA_CORE_MOTION_GLTF_EXPORT_H_
#define PERSONA_CORE_MOTION_GLTF_EXPORT_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/motion/motion_clip.h"
#include "core/motion/skeleton.h"

namespace persona::motion {

// The clip as a .glb file's bytes. INVALID_ARGUMENT when the clip does not
// validate or has no frames (a glTF animation needs a keyframe).
absl::StatusOr<std::string> MotionClipToGlb(const MotionClip& clip,
                                            const SmplxSkeleton& skeleton = SmplxSkeleton::Default());

// MotionClipToGlb, written to `path` (atomically).
absl::Status WriteGlb(const std::string& path, const MotionClip& clip,
                      const SmplxSkeleton& skeleton = SmplxSkeleton::Default());

// OK when `bytes` are a well-formed GLB container (header, a JSON chunk and
// an optional BIN chunk whose lengths add up). Checks the container only,
// not the glTF inside; INVALID_ARGUMENT naming `name` and the fault.
absl::Status CheckGlbContainer(absl::string_view bytes, absl::string_view name);

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_GLTF_EXPORT_H_
