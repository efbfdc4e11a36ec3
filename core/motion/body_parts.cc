#include "core/motion/body_parts.h"

#include <algorithm>

#include "core/motion/rotation.h"
#include "core/util/log.h"

namespace persona::motion {

void PoseToFeatureFrame(const float* poses165, const float* expressions100, float* frame) {
  for (int joint = 0; joint < kNumJoints; ++joint) {
    const int offset = JointFeatureOffset(joint);
    if (offset < 0) continue;
    // Double inside: the round trip then loses only the float rounding of
    // the stored rot6d.
    const double aa[3] = {poses165[3 * joint], poses165[3 * joint + 1], poses165[3 * joint + 2]};
    double rot6d[6];
    AxisAngleToRot6d(aa, rot6d);
    for (int k = 0; k < kRot6dDims; ++k) frame[offset + k] = static_cast<float>(rot6d[k]);
  }
  std::fill(frame + kTranslationFeatureOffset, frame + kTranslationFeatureOffset + 3, 0.0f);
  std::copy(expressions100, expressions100 + kNumExpressions, frame + kExpressionFeatureOffset);
}

void FeatureFrameToPose(const float* frame, float* poses165, float* expressions100) {
  for (int joint = 0; joint < kNumJoints; ++joint) {
    const int offset = JointFeatureOffset(joint);
    double aa[3] = {0, 0, 0};
    if (offset >= 0) {
      double rot6d[6];
      for (int k = 0; k < kRot6dDims; ++k) rot6d[k] = frame[offset + k];
      Rot6dToAxisAngle(rot6d, aa);
    }
    for (int k = 0; k < 3; ++k) poses165[3 * joint + k] = static_cast<float>(aa[k]);
  }
  std::copy(frame + kExpressionFeatureOffset, frame + kExpressionFeatureOffset + kNumExpressions,
            expressions100);
}

FeatureSequence ClipToFeatures(const MotionClip& clip) {
  FeatureSequence features;
  const size_t frames = static_cast<size_t>(std::max(0, clip.num_frames));
  if (clip.poses.size() != frames * kPoseDims || clip.expressions.size() != frames * kNumExpressions ||
      clip.trans.size() != frames * 3) {
    PERSONA_LOG(Error) << "ClipToFeatures: inconsistent clip, array sizes do not match num_frames"
                       << LogField("num_frames", clip.num_frames);
    return features;
  }
  features.num_frames = static_cast<int>(frames);
  features.values.assign(frames * kFrameFeatureDims, 0.0f);
  for (size_t t = 0; t < frames; ++t) {
    PoseToFeatureFrame(&clip.poses[t * kPoseDims], &clip.expressions[t * kNumExpressions],
                       features.Frame(static_cast<int>(t)));
  }
  // GestureLSM: x/z relative to frame 0, differenced, v[0] = v[1]; y absolute.
  for (size_t t = 0; t < frames; ++t) {
    float* translation = features.Frame(static_cast<int>(t)) + kTranslationFeatureOffset;
    const size_t from = t == 0 ? 0 : t - 1;
    const size_t to = t == 0 ? std::min<size_t>(1, frames - 1) : t;
    translation[0] = static_cast<float>((clip.trans[3 * to] - clip.trans[0]) - (clip.trans[3 * from] - clip.trans[0]));
    translation[1] = static_cast<float>(clip.trans[3 * t + 1]);
    translation[2] =
        static_cast<float>((clip.trans[3 * to + 2] - clip.trans[2]) - (clip.trans[3 * from + 2] - clip.trans[2]));
  }
  return features;
}

TranslationOrigin ClipOrigin(const MotionClip& clip) {
  if (clip.num_frames <= 0 || clip.trans.size() < 3) return {};
  return {clip.trans[0], clip.trans[2]};
}

void TranslationIntegrator::Next(const float* frame, double* trans3) {
  const float* translation = frame + kTranslationFeatureOffset;
  // Frame 0's delta is a copy of frame 1's (v[0] = v[1]) and is skipped.
  if (frames_ > 0) {
    x_ += translation[0];
    z_ += translation[2];
  }
  ++frames_;
  trans3[0] = x_;
  trans3[1] = translation[1];
  trans3[2] = z_;
}

MotionClip FeaturesToClip(const FeatureSequence& features, const TranslationOrigin& origin,
                          absl::Span<const float> betas) {
  const int frames = std::max(0, std::min<int>(features.num_frames,
                                               static_cast<int>(features.values.size() / kFrameFeatureDims)));
  MotionClip clip = ZeroMotionClip(frames);
  clip.betas.assign(betas.begin(), betas.end());
  TranslationIntegrator integrator(origin);
  for (int t = 0; t < frames; ++t) {
    FeatureFrameToPose(features.Frame(t), &clip.poses[static_cast<size_t>(t) * kPoseDims],
                       &clip.expressions[static_cast<size_t>(t) * kNumExpressions]);
    integrator.Next(features.Frame(t), &clip.trans[static_cast<size_t>(t) * 3]);
  }
  return clip;
}

}  // namespace persona::motion
