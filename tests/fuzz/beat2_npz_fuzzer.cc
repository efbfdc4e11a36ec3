// Fuzzes the BEAT2 motion reader and what runs on an accepted clip: the
// body-part features, their inverse and the writer.
#include <cstddef>
#include <cstdint>

#include "core/motion/body_parts.h"
#include "core/motion/motion_clip.h"
#include "core/util/log.h"
#include "tests/fuzz/fuzz_check.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  persona::SetMinLogLevel(persona::LogLevel::kError);  // Missing-key warnings.
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace persona::motion;
  auto clip = ReadBeat2NpzBytes(absl::string_view(reinterpret_cast<const char*>(data), size), "fuzz.npz");
  if (!clip.ok()) return 0;
  PERSONA_FUZZ_CHECK(clip->Validate("fuzz.npz").ok());
  const FeatureSequence features = ClipToFeatures(*clip);
  PERSONA_FUZZ_CHECK(features.num_frames == clip->num_frames);
  const MotionClip decoded = FeaturesToClip(features, ClipOrigin(*clip), clip->betas);
  PERSONA_FUZZ_CHECK(decoded.num_frames == clip->num_frames);
  auto written = WriteBeat2NpzBytes(*clip);
  PERSONA_FUZZ_CHECK(written.ok());
  auto reread = ReadBeat2NpzBytes(*written, "rewritten.npz");
  PERSONA_FUZZ_CHECK(reread.ok() && reread->poses == clip->poses && reread->trans == clip->trans);
  return 0;
}
