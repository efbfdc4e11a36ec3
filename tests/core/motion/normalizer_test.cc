#include "core/motion/normalizer.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/util/file_io.h"
#include "core/util/npy.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::motion {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

struct Stats {
  std::vector<float> mean330, std330;
  std::vector<double> trans_mean, trans_std;
};

Stats SyntheticStats() {
  Stats stats;
  for (int i = 0; i < 330; ++i) {
    stats.mean330.push_back(0.001f * i);
    stats.std330.push_back(0.1f + 0.001f * i);
  }
  stats.trans_mean = {-1e-5, 1.3, 2e-5};
  stats.trans_std = {0.004, 0.016, 0.006};
  return stats;
}

TEST(NormalizerTest, MapsGestureLsmStatsOntoThe421Layout) {
  const Stats stats = SyntheticStats();
  PERSONA_ASSERT_OK_AND_ASSIGN(
      Normalizer normalizer, Normalizer::FromBeat2Stats(stats.mean330, stats.std330, stats.trans_mean, stats.trans_std));
  ASSERT_EQ(normalizer.mean().size(), static_cast<size_t>(kFrameFeatureDims));
  ASSERT_EQ(normalizer.std().size(), static_cast<size_t>(kFrameFeatureDims));
  for (int joint = 0; joint < kNumJoints; ++joint) {
    const int offset = JointFeatureOffset(joint);
    if (offset < 0) continue;
    for (int k = 0; k < 6; ++k) {
      EXPECT_EQ(normalizer.mean()[offset + k], stats.mean330[6 * joint + k]) << joint;
      EXPECT_EQ(normalizer.std()[offset + k], stats.std330[6 * joint + k]) << joint;
    }
  }
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(normalizer.mean()[kTranslationFeatureOffset + k], static_cast<float>(stats.trans_mean[k]));
    EXPECT_EQ(normalizer.std()[kTranslationFeatureOffset + k], static_cast<float>(stats.trans_std[k]));
  }
  for (int d = kExpressionFeatureOffset; d < kFrameFeatureDims; ++d) {
    EXPECT_EQ(normalizer.mean()[d], 0.0f);
    EXPECT_EQ(normalizer.std()[d], 1.0f);
  }
}

TEST(NormalizerTest, DenormalizeInvertsNormalize) {
  const Stats stats = SyntheticStats();
  PERSONA_ASSERT_OK_AND_ASSIGN(
      Normalizer normalizer, Normalizer::FromBeat2Stats(stats.mean330, stats.std330, stats.trans_mean, stats.trans_std));
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> value(-2.0f, 2.0f);
  FeatureSequence features;
  features.num_frames = 20;
  features.values.resize(20 * kFrameFeatureDims);
  for (float& v : features.values) v = value(rng);
  const FeatureSequence original = features;
  normalizer.Normalize(&features);
  EXPECT_NE(features.values, original.values);
  normalizer.Denormalize(&features);
  for (size_t i = 0; i < features.values.size(); ++i) {
    ASSERT_NEAR(features.values[i], original.values[i], 1e-6f * (1.0f + std::abs(original.values[i]))) << i;
  }
  std::vector<float> frame(original.values.begin(), original.values.begin() + kFrameFeatureDims);
  normalizer.NormalizeFrame(frame.data());
  normalizer.DenormalizeFrame(frame.data());
  for (int d = 0; d < kFrameFeatureDims; ++d) EXPECT_NEAR(frame[d], original.values[d], 1e-6f);
}

TEST(NormalizerTest, TinyStdIsClampedSoNothingDividesByZero) {
  Stats stats = SyntheticStats();
  stats.std330[6 * 3] = 0.0f;  // spine1, first rot6d dim.
  PERSONA_ASSERT_OK_AND_ASSIGN(
      Normalizer normalizer, Normalizer::FromBeat2Stats(stats.mean330, stats.std330, stats.trans_mean, stats.trans_std));
  EXPECT_EQ(normalizer.std()[JointFeatureOffset(3)], Normalizer::kMinStd);
  std::vector<float> frame(kFrameFeatureDims, 0.5f);
  normalizer.NormalizeFrame(frame.data());
  for (float v : frame) EXPECT_TRUE(std::isfinite(v));
  normalizer.DenormalizeFrame(frame.data());
  EXPECT_NEAR(frame[JointFeatureOffset(3)], 0.5f, 1e-6f);
}

TEST(NormalizerTest, RejectsBadStatistics) {
  const Stats good = SyntheticStats();
  Stats stats = good;
  stats.mean330.pop_back();
  EXPECT_THAT(Normalizer::FromBeat2Stats(stats.mean330, stats.std330, stats.trans_mean, stats.trans_std),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("rot6d mean has 329 values, expected 330")));
  stats = good;
  stats.std330[7] = -1.0f;
  EXPECT_THAT(Normalizer::FromBeat2Stats(stats.mean330, stats.std330, stats.trans_mean, stats.trans_std),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("rot6d std[7]")));
  stats = good;
  stats.trans_mean[1] = NAN;
  EXPECT_THAT(Normalizer::FromBeat2Stats(stats.mean330, stats.std330, stats.trans_mean, stats.trans_std),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("trans mean[1]")));
  EXPECT_THAT(Normalizer::FromMeanStd(std::vector<float>(421), std::vector<float>(420)),
              StatusIs(absl::StatusCode::kInvalidArgument));
}

TEST(NormalizerTest, MeanStdConstructorRoundTripsAccessors) {
  const Stats stats = SyntheticStats();
  PERSONA_ASSERT_OK_AND_ASSIGN(
      Normalizer a, Normalizer::FromBeat2Stats(stats.mean330, stats.std330, stats.trans_mean, stats.trans_std));
  PERSONA_ASSERT_OK_AND_ASSIGN(Normalizer b, Normalizer::FromMeanStd(a.mean(), a.std()));
  EXPECT_TRUE(std::equal(a.mean().begin(), a.mean().end(), b.mean().begin()));
  EXPECT_TRUE(std::equal(a.std().begin(), a.std().end(), b.std().begin()));
  const Normalizer identity = Normalizer::Identity();
  std::vector<float> frame(kFrameFeatureDims, 0.25f);
  identity.NormalizeFrame(frame.data());
  EXPECT_EQ(frame, std::vector<float>(kFrameFeatureDims, 0.25f));
}

TEST(NormalizerTest, RealStatsNormaliseTheRealClipToModestValues) {
  PERSONA_REQUIRE_FIXTURE(npz_path, "2_scott_0_1_1.npz");
  const std::string dir = *persona::testing::Beat2FixtureDir();
  PERSONA_ASSERT_OK_AND_ASSIGN(Normalizer normalizer, Normalizer::LoadBeat2StatsDir(dir));
  EXPECT_NEAR(normalizer.std()[kTranslationFeatureOffset + 1], 0.016585058f, 1e-8f);
  EXPECT_NEAR(normalizer.mean()[kTranslationFeatureOffset + 1], 1.3067328f, 1e-6f);
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip clip, ReadBeat2Npz(npz_path));
  FeatureSequence features = ClipToFeatures(clip);
  normalizer.Normalize(&features);
  // With the joints mapped right, a speaker-2 test clip sits within a few
  // standard deviations of BEAT2's statistics; a wrong mapping puts dims
  // with std 1e-5 (the jaw's) thousands of deviations away.
  std::vector<float> magnitudes;
  for (int t = 0; t < features.num_frames; ++t) {
    for (int d = 0; d < kExpressionFeatureOffset; ++d) magnitudes.push_back(std::abs(features.Frame(t)[d]));
  }
  std::sort(magnitudes.begin(), magnitudes.end());
  EXPECT_LT(magnitudes[magnitudes.size() * 99 / 100], 10.0f);
  EXPECT_LT(magnitudes[magnitudes.size() / 2], 1.5f);
}

TEST(NormalizerTest, LoadErrorsNameTheFile) {
  const std::string dir = persona::testing::MakeTempDir("normalizer_stats");
  EXPECT_THAT(Normalizer::LoadBeat2StatsDir(dir),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("beatx_2_330_mean.npy")));
  const Stats stats = SyntheticStats();
  PERSONA_ASSERT_OK(WriteStringToFile(dir + "/beatx_2_330_mean.npy",
                                      SerializeNpy(NpyArray::FromFloats({330}, stats.mean330))));
  PERSONA_ASSERT_OK(WriteStringToFile(dir + "/beatx_2_330_std.npy",
                                      SerializeNpy(NpyArray::FromFloats({2, 165}, stats.std330))));
  EXPECT_THAT(Normalizer::LoadBeat2StatsDir(dir),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("beatx_2_330_std.npy: has shape (2, 165), expected (330,)")));
}

}  // namespace
}  // namespace persona::motion
