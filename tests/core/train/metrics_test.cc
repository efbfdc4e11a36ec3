// Sanity of the evaluation metrics on signals whose answer is known: FGD of
// a set against itself, beat consistency of motion whose velocity minima
// sit on (or between) audio onsets, onset detection of clicks, JRMSE and
// diversity of trivial motion.
#include "core/train/metrics.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/motion/smplx_layout.h"
#include "core/train/evaluator.h"
#include "core/train/onsets.h"
#include "tests/core/train/test_signals.h"

namespace persona::train {
namespace {

constexpr int kRate = 16000;
constexpr int kFps = 30;

using testing::ClickTrack;

// The whole body pitching about the pelvis at a rate that dips (to half
// its mean) every `period` seconds, the dips at `first_dip` + k * period.
motion::MotionClip PitchingClip(int frames, double period, double first_dip) {
  motion::MotionClip clip = motion::ZeroMotionClip(frames);
  const double rate = 1.0, omega = 2 * M_PI / period, depth = 0.5 * rate / omega;
  for (int t = 0; t < frames; ++t) {
    const double time = static_cast<double>(t) / kFps;
    // d/dt angle = rate + rate/2 cos(omega (time - first_dip) - pi): slowest at the dips.
    const double angle = rate * time + depth * std::sin(omega * (time - first_dip) - M_PI);
    clip.poses[static_cast<size_t>(t) * motion::kPoseDims + motion::kGlobalOrientOffset] = static_cast<float>(angle);
  }
  return clip;
}

std::vector<double> DipTimes(double first, double period, double end) {
  std::vector<double> times;
  for (double t = first; t < end; t += period) times.push_back(t);
  return times;
}

TEST(OnsetsTest, DetectsEveryClickWithinTwoHops) {
  const std::vector<double> clicks = DipTimes(0.5, 0.9, 7.5);
  const std::vector<double> onsets = DetectOnsets(ClickTrack(8.0, clicks));
  ASSERT_FALSE(onsets.empty());
  for (double click : clicks) {
    double nearest = 1e9;
    for (double onset : onsets) nearest = std::min(nearest, std::abs(onset - click));
    EXPECT_LT(nearest, 2 * 512.0 / kRate) << "click at " << click;
  }
  // Every detection belongs to a click (its start or its end).
  for (double onset : onsets) {
    double nearest = 1e9;
    for (double click : clicks) nearest = std::min(nearest, std::abs(onset - click));
    EXPECT_LT(nearest, 0.1) << "onset at " << onset;
  }
}

TEST(OnsetsTest, SilenceHasNoOnsets) {
  EXPECT_TRUE(DetectOnsets(std::vector<float>(kRate * 3, 0.0f)).empty());
}

TEST(OnsetsTest, PeakPickingFollowsLibrosaWindows) {
  // pre_max 0 / post_max 1 make every frame its own maximum; only the
  // moving-average test (x >= mean(x[n-3 : n+4]) + delta) decides.
  const std::vector<float> x = {0, 0, 1, 0, 0, 0, 0.5f, 0.52f, 0, 0};
  EXPECT_THAT(PickPeaks(x, 0, 1, 3, 4, 0.07, 0), ::testing::ElementsAre(2, 6, 7));
  // A wider maximum window keeps only the larger of neighbouring peaks and
  // `wait` skips frames after a peak.
  EXPECT_THAT(PickPeaks(x, 1, 2, 3, 4, 0.07, 0), ::testing::ElementsAre(2, 7));
  EXPECT_THAT(PickPeaks(x, 0, 1, 3, 4, 0.07, 4), ::testing::ElementsAre(2, 7));
}

TEST(BeatConsistencyTest, NearOneWhenVelocityMinimaSitOnOnsetsAndLowWhenShifted) {
  const int frames = 12 * kFps;
  const double period = 1.2;
  const std::vector<double> dips = DipTimes(2.3, period, 10.0);
  const std::vector<float> audio = ClickTrack(12.0, dips);
  BeatConsistencyOptions options;

  auto score = [&](double first_dip) {
    const std::vector<float> positions = MetricJointPositions(PitchingClip(frames, period, first_dip), false);
    // The motion's own mean speed as the normaliser: slowest frames at 0.5.
    const std::vector<float> mean_velocity = MeanJointSpeeds(positions, frames, kFps);
    return BeatConsistency(positions, frames, audio, mean_velocity, options);
  };
  const std::optional<double> aligned = score(2.3);
  const std::optional<double> shifted = score(2.3 + period / 2);
  ASSERT_TRUE(aligned.has_value());
  ASSERT_TRUE(shifted.has_value());
  EXPECT_GT(*aligned, 0.9);
  EXPECT_LT(*shifted, 0.3);
}

TEST(BeatConsistencyTest, StillMotionHasNoBeatsAndScoresZero) {
  const int frames = 8 * kFps;
  const std::vector<float> audio = ClickTrack(8.0, DipTimes(2.5, 1.0, 6.0));
  const std::vector<float> positions = MetricJointPositions(motion::ZeroMotionClip(frames), false);
  const std::vector<float> mean_velocity(motion::kNumJoints, 0.05f);
  std::optional<double> bc = BeatConsistency(positions, frames, audio, mean_velocity, BeatConsistencyOptions());
  ASSERT_TRUE(bc.has_value());
  EXPECT_EQ(*bc, 0.0);
}

TEST(BeatConsistencyTest, SequencesShorterThanTheTrimsAreNotScored) {
  const int frames = 100;  // Under 2 x 60 trimmed frames.
  const std::vector<float> positions = MetricJointPositions(motion::ZeroMotionClip(frames), false);
  EXPECT_FALSE(BeatConsistency(positions, frames, ClickTrack(frames / 30.0, {1.0}),
                               std::vector<float>(motion::kNumJoints, 1.0f), BeatConsistencyOptions())
                   .has_value());
}

TEST(VelocityMinimaTest, MatchesArgrelextremaWithClippedEnds) {
  // Strict minima over 2 neighbours each side; the ends never count and
  // a minimum below the threshold is dropped.
  const std::vector<float> speed = {0.1f, 0.9f, 0.8f, 0.5f, 0.8f, 0.9f, 0.2f, 0.9f, 1.0f, 1.0f, 0.9f};
  EXPECT_THAT(VelocityMinima(speed, 0, 11, 2, 0.3), ::testing::ElementsAre(3));
  EXPECT_THAT(VelocityMinima(speed, 0, 11, 2, 0.0), ::testing::ElementsAre(3, 6));
  // Window-relative indices.
  EXPECT_THAT(VelocityMinima(speed, 2, 9, 2, 0.0), ::testing::ElementsAre(1, 4));
}

TEST(AlignmentScoreTest, IsTheMeanOverAudioOnsetsOfAGaussianOfTheNearestBeat) {
  const std::vector<double> beats = {1.0, 2.0};
  const std::vector<double> onsets = {1.0, 2.3};
  EXPECT_NEAR(AlignmentScore(beats, onsets, 0.3), (1.0 + std::exp(-0.09 / 0.18)) / 2, 1e-12);
  EXPECT_EQ(AlignmentScore({}, onsets, 0.3), 0.0);
}

TEST(FrechetDistanceTest, IsZeroForASetAgainstItself) {
  std::mt19937 random(5);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  const int rows = 300, dims = 24;
  std::vector<float> a(rows * dims);
  for (int i = 0; i < rows; ++i) {
    for (int d = 0; d < dims; ++d) a[i * dims + d] = normal(random) * (1.0f + d % 5) + (i % 3 == 0 ? 0.5f * d : 0.0f);
  }
  absl::StatusOr<double> self = FrechetDistance(a, a, dims);
  ASSERT_TRUE(self.ok()) << self.status();
  EXPECT_NEAR(*self, 0.0, 1e-8);

  // A mean shift of s in every dim adds dims * s^2.
  std::vector<float> shifted = a;
  for (float& v : shifted) v += 0.5f;
  absl::StatusOr<double> moved = FrechetDistance(a, shifted, dims);
  ASSERT_TRUE(moved.ok());
  EXPECT_NEAR(*moved, dims * 0.25, 1e-3);

  // Doubling the spread adds the trace of the covariance (tr S + 4 tr S - 4 tr S).
  std::vector<float> wide = a;
  double trace = 0;
  for (int d = 0; d < dims; ++d) {
    double mean = 0, var = 0;
    for (int i = 0; i < rows; ++i) mean += a[i * dims + d];
    mean /= rows;
    for (int i = 0; i < rows; ++i) var += (a[i * dims + d] - mean) * (a[i * dims + d] - mean);
    trace += var / (rows - 1);
    for (int i = 0; i < rows; ++i) wide[i * dims + d] = static_cast<float>(mean + 2 * (a[i * dims + d] - mean));
  }
  absl::StatusOr<double> spread = FrechetDistance(a, wide, dims);
  ASSERT_TRUE(spread.ok());
  EXPECT_NEAR(*spread, trace, 1e-3 * trace);
}

TEST(FrechetDistanceTest, RejectsTooFewRows) {
  EXPECT_FALSE(FrechetDistance(std::vector<float>(4), std::vector<float>(8), 4).ok());
}

TEST(JrmseTest, PerPartMeanSquaredErrorWeightedByTheAppendixDims) {
  motion::FeatureSequence a, b;
  a.num_frames = b.num_frames = 3;
  a.values.assign(3 * motion::kFrameFeatureDims, 0.0f);
  b.values = a.values;
  EXPECT_EQ(Jrmse(a, b).weighted, 0.0);
  // Every hands value off by 0.5: hands JRMSE 0.25, weighted 180/415 of it.
  for (int t = 0; t < 3; ++t) {
    for (int d = 0; d < motion::kHandsDims; ++d) b.Frame(t)[motion::kHandsOffset + d] = 0.5f;
  }
  PartErrors errors = Jrmse(a, b);
  EXPECT_NEAR(errors.part[1], 0.25, 1e-12);
  EXPECT_EQ(errors.part[0], 0.0);
  EXPECT_EQ(errors.part[3], 0.0);
  EXPECT_NEAR(errors.weighted, 0.25 * 180.0 / 415.0, 1e-12);
}

TEST(L1DiversityTest, ZeroForStillMotionAndGrowsWithAmplitude) {
  const int frames = 30;  // One second: about 1 rad of pitch, doubled below (no wrap-around).
  L1Diversity still;
  still.Add(MetricJointPositions(motion::ZeroMotionClip(frames), false), frames);
  EXPECT_EQ(still.Value(), 0.0);
  L1Diversity small, large;
  small.Add(MetricJointPositions(PitchingClip(frames, 1.0, 0.5), false), frames);
  motion::MotionClip wider = PitchingClip(frames, 1.0, 0.5);
  for (float& v : wider.poses) v *= 2;
  large.Add(MetricJointPositions(wider, false), frames);
  EXPECT_GT(small.Value(), 0.0);
  EXPECT_GT(large.Value(), small.Value());
}

}  // namespace
}  // namespace persona::train
