// TalkSHOW / SHOW clips (SMPL-X fitted to talk-show video) as BEAT2-layout
// motion. Pure functions; thread-safe.
//
// A TalkSHOW npz holds, per 30 fps frame, 'global_orient' (T,3) in camera
// space (x right, y down, z away from the camera: the subject faces it),
// 'body_pose_axis' (T,63), 'jaw_pose', 'leye_pose', 'reye_pose' (T,3),
// 'left_hand_pose' and 'right_hand_pose' (T,12: MANO PCA coefficients),
// 'expression' (T,100), 'betas' (300), 'transl' (T,3) and 'camera_transl' (3)
// (the body's offset from the fitting camera).
#ifndef PERSONA_CORE_DATA_TALKSHOW_H_
#define PERSONA_CORE_DATA_TALKSHOW_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/data/imported_motion.h"

namespace persona::data {

// The clip in BEAT2's layout and frame: the root rotation and translation
// turned from camera space into BEAT2's (y up, the subject facing +z) by a
// half turn about x; the translation made relative to the first frame's
// horizontal position and put at `first_frame_height_m` (a video fit knows no
// floor). Body, jaw, eyes and expressions are copied. The hands are unknown
// (the MANO PCA basis their 12 coefficients need is not available): they are
// left at the rest pose and marked so. INVALID_ARGUMENT naming the file and
// key for a missing key, a wrong shape or dtype, or a non-finite value.
absl::StatusOr<ImportedMotion> ReadTalkShowNpz(const std::string& path, double first_frame_height_m = 1.0);
absl::StatusOr<ImportedMotion> ReadTalkShowNpzBytes(absl::string_view bytes, absl::string_view name,
                                                    double first_frame_height_m = 1.0);

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_TALKSHOW_H_
