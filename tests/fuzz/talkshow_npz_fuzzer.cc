// Fuzzes the TalkSHOW importer and what an accepted clip goes through next:
// the body-part features and the BEAT2 writer.
#include <cstddef>
#include <cstdint>

#include "core/data/talkshow.h"
#include "core/motion/body_parts.h"
#include "core/motion/motion_clip.h"
#include "tests/fuzz/fuzz_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace persona;
  auto imported =
      data::ReadTalkShowNpzBytes(absl::string_view(reinterpret_cast<const char*>(data), size), "fuzz.npz");
  if (!imported.ok()) return 0;
  const motion::MotionClip& clip = imported->clip;
  PERSONA_FUZZ_CHECK(clip.Validate("fuzz.npz").ok());
  PERSONA_FUZZ_CHECK(!imported->Known(motion::BodyPart::kHands));
  const motion::FeatureSequence features = motion::ClipToFeatures(clip);
  PERSONA_FUZZ_CHECK(features.num_frames == clip.num_frames);
  PERSONA_FUZZ_CHECK(motion::WriteBeat2NpzBytes(clip).ok());
  return 0;
}
