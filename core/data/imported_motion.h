// Motion imported from a source that may not capture every body part
// (TalkSHOW video fits, BVH mocap). A value type; not synchronised.
#ifndef PERSONA_CORE_DATA_IMPORTED_MOTION_H_
#define PERSONA_CORE_DATA_IMPORTED_MOTION_H_

#include <array>

#include "core/motion/motion_clip.h"
#include "core/motion/smplx_layout.h"

namespace persona::data {

// A clip in BEAT2's layout and which of its parts hold real motion (indexed
// by motion::BodyPart). Parts that are not known hold the rest pose and must
// not be learnt from or used as style.
struct ImportedMotion {
  motion::MotionClip clip;
  std::array<bool, motion::kNumBodyParts> part_known{true, true, true, true};

  bool Known(motion::BodyPart part) const { return part_known[static_cast<int>(part)]; }
};

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_IMPORTED_MOTION_H_
