// Conversion between BEAT2 motion (axis-angle poses, expressions,
// translation) and PersonaGest's 421-d per-frame features: rot6d of the
// joints of each body part, lower's translation features and face's jaw +
// expressions (layout in smplx_layout.h, rationale in docs/data.md).
//
// Translation features follow GestureLSM: x and z are frame-to-frame deltas
// of the position relative to the first frame, with v[0] = v[1]; y is the
// absolute height. Because v[0] carries no information, the inverse takes
// frame 0's x/z from a TranslationOrigin and integrates p[t] = p[t-1] + v[t]
// for t >= 1 (in double), so clip -> features -> clip reproduces `trans`.
#ifndef PERSONA_CORE_MOTION_BODY_PARTS_H_
#define PERSONA_CORE_MOTION_BODY_PARTS_H_

#include <vector>

#include "absl/types/span.h"
#include "core/motion/motion_clip.h"
#include "core/motion/smplx_layout.h"

namespace persona::motion {

// Frame features of a clip, row-major num_frames x kFrameFeatureDims. A
// value type; not synchronised.
struct FeatureSequence {
  int num_frames = 0;
  std::vector<float> values;  // num_frames * kFrameFeatureDims.

  float* Frame(int t) { return values.data() + static_cast<size_t>(t) * kFrameFeatureDims; }
  const float* Frame(int t) const { return values.data() + static_cast<size_t>(t) * kFrameFeatureDims; }
};

// The horizontal position (metres) of a sequence's first frame, which the
// translation deltas cannot carry. A value type.
struct TranslationOrigin {
  double x = 0;
  double z = 0;
};

// Un-normalised features of `clip`, which must pass clip.Validate(); an
// inconsistent clip gives an empty sequence (and an error log line).
FeatureSequence ClipToFeatures(const MotionClip& clip);

// The origin FeaturesToClip needs to give back `clip`'s translation: its
// first frame's x and z (zero for an empty clip).
TranslationOrigin ClipOrigin(const MotionClip& clip);

// Un-normalised features -> clip: rot6d -> axis-angle for the 53 modelled
// joints (eyes stay zero), expressions copied, translation re-integrated
// from `origin` (see the file comment). `betas` are copied into the clip.
MotionClip FeaturesToClip(const FeatureSequence& features, const TranslationOrigin& origin,
                          absl::Span<const float> betas);

// One frame of features -> the 165 axis-angle pose values (eyes zero) and
// the 100 expressions. Translation needs state: see TranslationIntegrator.
// Thread-safe; used by the streaming engine.
void FeatureFrameToPose(const float* feature_frame, float* poses165, float* expressions100);

// One frame of pose + expressions -> its 421 features, with the three
// translation features set to zero (they need neighbouring frames).
void PoseToFeatureFrame(const float* poses165, const float* expressions100, float* feature_frame);

// Integrates lower's translation features frame by frame, as FeaturesToClip
// does: the first frame sits at the origin, later frames add their deltas.
// Not thread-safe; one per stream.
class TranslationIntegrator {
 public:
  explicit TranslationIntegrator(const TranslationOrigin& origin) : x_(origin.x), z_(origin.z) {}

  // Writes the next frame's translation (x, y, z in metres) to `trans3`.
  void Next(const float* feature_frame, double* trans3);

  // Frames integrated so far.
  int64_t frames() const { return frames_; }

 private:
  double x_;
  double z_;
  int64_t frames_ = 0;
};

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_BODY_PARTS_H_
