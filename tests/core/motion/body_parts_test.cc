#include "core/motion/body_parts.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "core/motion/normalizer.h"
#include "core/motion/rotation.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::motion {
namespace {

MotionClip RandomClip(int frames, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> angle(-1.2f, 1.2f);
  std::uniform_real_distribution<double> step(-0.01, 0.01);
  MotionClip clip = ZeroMotionClip(frames);
  for (float& v : clip.poses) v = angle(rng);
  for (float& v : clip.expressions) v = angle(rng);
  double x = 0.3, z = -0.2;
  for (int t = 0; t < frames; ++t) {
    x += step(rng);
    z += step(rng);
    clip.trans[3 * t] = x;
    clip.trans[3 * t + 1] = 1.3 + step(rng);
    clip.trans[3 * t + 2] = z;
  }
  return clip;
}

// Largest component-wise difference of canonical axis-angles over the
// modelled joints (all but the eyes).
double MaxPoseError(const MotionClip& a, const MotionClip& b) {
  double worst = 0;
  for (int t = 0; t < a.num_frames; ++t) {
    for (int joint = 0; joint < kNumJoints; ++joint) {
      if (JointFeatureOffset(joint) < 0) continue;
      double ca[3], cb[3];
      const double pa[3] = {a.poses[t * kPoseDims + 3 * joint], a.poses[t * kPoseDims + 3 * joint + 1],
                            a.poses[t * kPoseDims + 3 * joint + 2]};
      const double pb[3] = {b.poses[t * kPoseDims + 3 * joint], b.poses[t * kPoseDims + 3 * joint + 1],
                            b.poses[t * kPoseDims + 3 * joint + 2]};
      CanonicalAxisAngle(pa, ca);
      CanonicalAxisAngle(pb, cb);
      for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(ca[k] - cb[k]));
    }
  }
  return worst;
}

double MaxTransError(const MotionClip& a, const MotionClip& b) {
  double worst = 0;
  for (size_t i = 0; i < a.trans.size(); ++i) worst = std::max(worst, std::abs(a.trans[i] - b.trans[i]));
  return worst;
}

// Done-when: npz -> parts -> normalise -> denormalise -> npz reproduces the
// 53 modelled joints to 1e-5 rad and trans to 1e-6 m.
TEST(BodyPartsTest, RealFixtureRoundTripsThroughNormalisedParts) {
  PERSONA_REQUIRE_FIXTURE(npz_path, "2_scott_0_1_1.npz");
  PERSONA_REQUIRE_FIXTURE(stats_path, "beatx_2_330_mean.npy");
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip original, ReadBeat2Npz(npz_path));
  PERSONA_ASSERT_OK_AND_ASSIGN(Normalizer normalizer,
                               Normalizer::LoadBeat2StatsDir(*persona::testing::Beat2FixtureDir()));
  FeatureSequence features = ClipToFeatures(original);
  ASSERT_EQ(features.num_frames, original.num_frames);
  normalizer.Normalize(&features);
  normalizer.Denormalize(&features);
  const MotionClip decoded = FeaturesToClip(features, ClipOrigin(original), original.betas);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, WriteBeat2NpzBytes(decoded));
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip reread, ReadBeat2NpzBytes(bytes, "decoded.npz"));

  ASSERT_EQ(reread.num_frames, original.num_frames);
  const double pose_error = MaxPoseError(original, reread);
  const double trans_error = MaxTransError(original, reread);
  RecordProperty("max_pose_error_rad", absl::StrCat(pose_error));
  RecordProperty("max_trans_error_m", absl::StrCat(trans_error));
  EXPECT_LT(pose_error, 1e-5);
  EXPECT_LT(trans_error, 1e-6);
  for (int t = 0; t < reread.num_frames; ++t) {
    for (int k = kLeftEyeOffset; k < kRightEyeOffset + 3; ++k) {
      ASSERT_EQ(reread.poses[t * kPoseDims + k], 0.0f) << "eyes are not modelled";
    }
  }
  double expression_error = 0;
  for (size_t i = 0; i < original.expressions.size(); ++i) {
    expression_error = std::max<double>(expression_error, std::abs(original.expressions[i] - reread.expressions[i]));
  }
  EXPECT_LT(expression_error, 1e-6);
  EXPECT_EQ(reread.betas, original.betas);
}

TEST(BodyPartsTest, TranslationFeaturesFollowGestureLsm) {
  const MotionClip clip = RandomClip(6, 1);
  const FeatureSequence features = ClipToFeatures(clip);
  for (int t = 1; t < 6; ++t) {
    const float* v = features.Frame(t) + kTranslationFeatureOffset;
    EXPECT_FLOAT_EQ(v[0], static_cast<float>(clip.trans[3 * t] - clip.trans[3 * (t - 1)]));
    EXPECT_FLOAT_EQ(v[1], static_cast<float>(clip.trans[3 * t + 1]));
    EXPECT_FLOAT_EQ(v[2], static_cast<float>(clip.trans[3 * t + 2] - clip.trans[3 * (t - 1) + 2]));
  }
  const float* v0 = features.Frame(0) + kTranslationFeatureOffset;
  const float* v1 = features.Frame(1) + kTranslationFeatureOffset;
  EXPECT_EQ(v0[0], v1[0]);  // v[0] = v[1].
  EXPECT_EQ(v0[2], v1[2]);
  EXPECT_FLOAT_EQ(v0[1], static_cast<float>(clip.trans[1]));
}

TEST(BodyPartsTest, RandomClipsRoundTripIncludingTranslation) {
  for (int frames : {1, 2, 50}) {
    const MotionClip clip = RandomClip(frames, frames);
    const MotionClip back = FeaturesToClip(ClipToFeatures(clip), ClipOrigin(clip), clip.betas);
    ASSERT_EQ(back.num_frames, frames);
    EXPECT_LT(MaxPoseError(clip, back), 2e-6) << frames;
    EXPECT_LT(MaxTransError(clip, back), 1e-6) << frames;
    EXPECT_EQ(back.expressions, clip.expressions);
  }
}

TEST(BodyPartsTest, PartsHoldTheirJointsOnly) {
  MotionClip clip = ZeroMotionClip(1);
  const FeatureSequence rest = ClipToFeatures(clip);
  clip.poses[kJawOffset] = 0.4f;  // Jaw: the face part's first 6 dims.
  const FeatureSequence jaw = ClipToFeatures(clip);
  for (int d = 0; d < kFrameFeatureDims; ++d) {
    const bool in_jaw = d >= kJawFeatureOffset && d < kJawFeatureOffset + 6;
    if (!in_jaw) {
      EXPECT_EQ(jaw.values[d], rest.values[d]) << d;
    }
  }
  EXPECT_NE(jaw.values[kJawFeatureOffset + 4], rest.values[kJawFeatureOffset + 4]);
  clip.poses[kLeftEyeOffset] = 0.3f;  // Eyes are in no part.
  EXPECT_EQ(ClipToFeatures(clip).values, jaw.values);
  // Rest pose rot6d is [1 0 0 0 1 0] for every modelled joint.
  EXPECT_EQ(rest.values[kUpperOffset], 1.0f);
  EXPECT_EQ(rest.values[kUpperOffset + 4], 1.0f);
  EXPECT_EQ(rest.values[kUpperOffset + 1], 0.0f);
}

TEST(BodyPartsTest, StreamingConvertersMatchTheSequenceDecoder) {
  const MotionClip clip = RandomClip(12, 5);
  const FeatureSequence features = ClipToFeatures(clip);
  const TranslationOrigin origin = ClipOrigin(clip);
  const MotionClip decoded = FeaturesToClip(features, origin, clip.betas);
  TranslationIntegrator integrator(origin);
  for (int t = 0; t < features.num_frames; ++t) {
    float poses[kPoseDims], expressions[kNumExpressions];
    FeatureFrameToPose(features.Frame(t), poses, expressions);
    double trans[3];
    integrator.Next(features.Frame(t), trans);
    for (int k = 0; k < kPoseDims; ++k) ASSERT_EQ(poses[k], decoded.poses[t * kPoseDims + k]);
    for (int k = 0; k < kNumExpressions; ++k) ASSERT_EQ(expressions[k], decoded.expressions[t * kNumExpressions + k]);
    for (int k = 0; k < 3; ++k) ASSERT_EQ(trans[k], decoded.trans[t * 3 + k]);
  }
  EXPECT_EQ(integrator.frames(), 12);
  float frame[kFrameFeatureDims];
  PoseToFeatureFrame(&clip.poses[0], &clip.expressions[0], frame);
  for (int d = 0; d < kFrameFeatureDims; ++d) {
    if (d >= kTranslationFeatureOffset && d < kTranslationFeatureOffset + 3) continue;
    ASSERT_EQ(frame[d], features.values[d]) << d;
  }
}

TEST(BodyPartsTest, InconsistentClipGivesAnEmptySequence) {
  MotionClip clip = ZeroMotionClip(3);
  clip.trans.pop_back();
  ::testing::internal::CaptureStderr();
  const FeatureSequence features = ClipToFeatures(clip);
  ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(features.num_frames, 0);
  EXPECT_TRUE(features.values.empty());
}

}  // namespace
}  // namespace persona::motion
