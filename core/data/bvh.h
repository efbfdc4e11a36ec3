// BVH motion capture files (any rig) and their retargeting onto the SMPL-X
// skeleton, so a mocap clip can be training data or a style reference.
// Pure functions; thread-safe.
#ifndef PERSONA_CORE_DATA_BVH_H_
#define PERSONA_CORE_DATA_BVH_H_

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/data/imported_motion.h"

namespace persona::data {

enum class BvhChannel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

// One joint of a BVH hierarchy. End sites are not joints.
struct BvhJoint {
  std::string name;
  int parent = -1;                      // Index into BvhMotion::joints; -1 for the root.
  std::array<double, 3> offset{};       // From the parent, in the file's units.
  std::vector<BvhChannel> channels;     // In the file's order (rotations compose left to right).
  int first_channel = 0;                // Column of channels[0] in a frame's values.
};

// A parsed BVH file: joints in file order (every parent before its
// children), and per frame one value per channel (degrees, file units).
struct BvhMotion {
  std::vector<BvhJoint> joints;
  int num_frames = 0;
  double frame_time_seconds = 0;
  int channels_per_frame = 0;
  std::vector<float> values;  // num_frames * channels_per_frame.
};

// Limits a BVH must keep, checked before anything it declares is allocated.
struct BvhLimits {
  int max_joints = 512;
  int max_frames = 30 * 60 * 20;  // 20 minutes at 30 fps.
};

// Parses BVH text: HIERARCHY (ROOT, JOINT, End Site, OFFSET, CHANNELS with
// 0 to 6 distinct channels in any order), then MOTION ("Frames:",
// "Frame Time:" and exactly Frames x channels finite values). Joint names
// must be unique. INVALID_ARGUMENT as "<name>:<line>: <what is wrong>".
absl::StatusOr<BvhMotion> ParseBvh(absl::string_view text, absl::string_view name, const BvhLimits& limits = {});

// The clip on the SMPL-X skeleton at 30 fps. Each SMPL-X joint takes the
// rig joint whose name the built-in table lists for it (ZEGGS, Mixamo with
// or without "mixamorig:" and similar namespaces, and common mocap names;
// case, '_' and ' ' ignored). The rig's axes are found from its rest pose
// (up: hips to head; left: right hip to left hip), so y-up and z-up files
// both work. Rotations are retargeted in world space with a per-joint
// rest-pose alignment (the rotation taking SMPL-X's rest bone direction onto
// the rig's), so a T- or A-pose rig gives the same motion; rig joints between
// mapped ones (a fourth spine joint, a second neck joint) fold into the next
// mapped joint. The translation is scaled by the ratio of leg lengths, its
// first frame put at the horizontal origin and the rig's rest height
// standing on the floor. The face is unknown (jaw, eyes and expressions
// rest); the hands are known only when all 30 finger joints map. Spine
// joints, collars and toes may be missing (a missing spine joint's or
// collar's rotation folds into the next mapped joint; toes rest); hips,
// knees, ankles, neck, head, shoulders, elbows and wrists must map. Other frame rates are resampled to 30 fps
// (rotations slerped). INVALID_ARGUMENT naming `name` and the SMPL-X joints
// that no rig joint maps to (with the names tried).
absl::StatusOr<ImportedMotion> RetargetBvhToSmplx(const BvhMotion& bvh, absl::string_view name);

// ParseBvh then RetargetBvhToSmplx.
absl::StatusOr<ImportedMotion> ReadBvhBytes(absl::string_view bytes, absl::string_view name,
                                            const BvhLimits& limits = {});
absl::StatusOr<ImportedMotion> ReadBvh(const std::string& path, const BvhLimits& limits = {});

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_BVH_H_
