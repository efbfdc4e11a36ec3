// The motion files persona-client writes: BEAT2 npz (everything the server
// sends), BVH and glTF binary (the skeleton animated, for animation tools and
// 3-D viewers; core/motion/bvh_export.h and gltf_export.h say what they hold).
// Pure functions; thread-safe.
#ifndef PERSONA_CLIENT_MOTION_FILES_H_
#define PERSONA_CLIENT_MOTION_FILES_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/motion/motion_clip.h"

namespace persona::client {

enum class MotionFileFormat { kBeat2Npz, kBvh, kGlb };

// ".npz", ".bvh" or ".glb".
absl::string_view MotionFileExtension(MotionFileFormat format);

// The format a path's extension names (case-insensitive); INVALID_ARGUMENT
// naming the path and the extensions there are.
absl::StatusOr<MotionFileFormat> MotionFileFormatOfPath(const std::string& path);

// "npz", "bvh" or "glb" (the --format flag); INVALID_ARGUMENT otherwise.
absl::StatusOr<MotionFileFormat> ParseMotionFileFormat(absl::string_view name);

// Writes `clip` to `path` in `format`, atomically.
absl::Status WriteMotionFile(const std::string& path, const motion::MotionClip& clip, MotionFileFormat format);

// OK when the file at `path` is a complete file of `format` (an npz that
// loads, a BVH that parses, a well-formed GLB container): what a resumed
// batch run may keep.
absl::Status CheckMotionFile(const std::string& path, MotionFileFormat format);

}  // namespace persona::client

#endif  // PERSONA_CLIENT_MOTION_FILES_H_
