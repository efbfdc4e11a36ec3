// Fuzzes the BVH parser and the SMPL-X retarget, and what an accepted clip
// goes through next: the body-part features and the BEAT2 writer.
#include <cstddef>
#include <cstdint>

#include "core/data/bvh.h"
#include "core/motion/body_parts.h"
#include "core/motion/motion_clip.h"
#include "tests/fuzz/fuzz_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace persona;
  data::BvhLimits limits;
  limits.max_frames = 2000;  // Keeps each input fast; the limit itself is tested.
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  auto bvh = data::ParseBvh(text, "fuzz.bvh", limits);
  if (!bvh.ok()) return 0;
  PERSONA_FUZZ_CHECK(bvh->values.size() == static_cast<size_t>(bvh->num_frames) * bvh->channels_per_frame);
  auto imported = data::RetargetBvhToSmplx(*bvh, "fuzz.bvh");
  if (!imported.ok()) return 0;
  const motion::MotionClip& clip = imported->clip;
  PERSONA_FUZZ_CHECK(clip.Validate("fuzz.bvh").ok());
  PERSONA_FUZZ_CHECK(!imported->Known(motion::BodyPart::kFace));
  const motion::FeatureSequence features = motion::ClipToFeatures(clip);
  PERSONA_FUZZ_CHECK(features.num_frames == clip.num_frames);
  PERSONA_FUZZ_CHECK(motion::WriteBeat2NpzBytes(clip).ok());
  return 0;
}
