// The listening measures on constructed signals whose answer is known: a
// jaw that follows the loudness envelope, a face whose expressions encode
// it, motion beats on (or off) the audio onsets, sinusoidal joints of known
// frequency, silences and joins.
#include "core/train/listening_metrics.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/audio/features.h"
#include "core/motion/smplx_layout.h"
#include "tests/core/train/test_signals.h"

namespace persona::train {
namespace {

constexpr int kRate = 16000;
constexpr int kFps = 30;
constexpr int kJoints = motion::kNumJoints;

// A slowly varying loudness envelope in [0.05, 1] per frame (syllable-like:
// a few bumps a second), with its seed.
std::vector<float> Envelope(int frames, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> phase(0, 2 * M_PI);
  const double p1 = phase(random), p2 = phase(random);
  std::vector<float> envelope(frames);
  for (int t = 0; t < frames; ++t) {
    const double time = static_cast<double>(t) / kFps;
    const double value = 0.5 + 0.3 * std::sin(2 * M_PI * 3.1 * time + p1) + 0.2 * std::sin(2 * M_PI * 0.7 * time + p2);
    envelope[t] = static_cast<float>(std::clamp(value, 0.05, 1.0));
  }
  return envelope;
}

// Noise whose RMS in each motion frame follows `envelope`.
std::vector<float> ModulatedNoise(const std::vector<float>& envelope, unsigned seed) {
  std::mt19937 random(seed);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  const int frames = static_cast<int>(envelope.size());
  std::vector<float> samples(static_cast<size_t>(audio::MotionFrameStartSample(frames)));
  for (int t = 0; t < frames; ++t) {
    for (int64_t i = audio::MotionFrameStartSample(t); i < audio::MotionFrameStartSample(t + 1); ++i) {
      samples[i] = 0.1f * envelope[t] * noise(random);
    }
  }
  return samples;
}

// Positions (frames x 55 x 3) with every joint at rest except `joint`,
// which moves along x by track(t).
std::vector<float> Track(int frames, int joint, const std::function<double(double)>& track) {
  std::vector<float> positions(static_cast<size_t>(frames) * kJoints * 3, 0.0f);
  for (int t = 0; t < frames; ++t) {
    positions[(static_cast<size_t>(t) * kJoints + joint) * 3] = static_cast<float>(track(static_cast<double>(t) / kFps));
  }
  return positions;
}

TEST(FrameRmsTest, EqualsTheAmplitudeOfASineOverRootTwoAndCountsMissingSamplesAsSilence) {
  std::vector<float> sine(kRate);
  for (int i = 0; i < kRate; ++i) sine[i] = 0.5f * static_cast<float>(std::sin(2 * M_PI * 600.0 * i / kRate));
  const std::vector<float> rms = FrameRms(sine, 31);
  ASSERT_EQ(rms.size(), 31u);
  for (int t = 0; t < 30; ++t) EXPECT_NEAR(rms[t], 0.5 / std::sqrt(2.0), 0.01) << t;
  EXPECT_EQ(rms[30], 0.0f);
}

TEST(LipSyncTest, AJawThatFollowsTheLoudnessScoresNearOneAndAStillOneHasNoCorrelation) {
  const int frames = 600;
  const std::vector<float> envelope = Envelope(frames, 1);
  const std::vector<float> rms = FrameRms(ModulatedNoise(envelope, 2), frames);
  motion::MotionClip clip = motion::ZeroMotionClip(frames);
  for (int t = 0; t < frames; ++t) {
    clip.poses[static_cast<size_t>(t) * motion::kPoseDims + motion::kJawOffset] = 0.3f * envelope[t];
  }
  const std::optional<double> r = PearsonR(JawOpening(clip), rms);
  ASSERT_TRUE(r.has_value());
  EXPECT_GT(*r, 0.95);

  // The same jaw a second late follows the loudness much less.
  motion::MotionClip late = motion::ZeroMotionClip(frames);
  for (int t = kFps; t < frames; ++t) {
    late.poses[static_cast<size_t>(t) * motion::kPoseDims + motion::kJawOffset] = 0.3f * envelope[t - kFps];
  }
  EXPECT_LT(*PearsonR(JawOpening(late), rms), 0.5);
  EXPECT_FALSE(PearsonR(JawOpening(motion::ZeroMotionClip(frames)), rms).has_value());
}

TEST(MouthReadoutTest, ReadsLoudnessFromExpressionsThatEncodeItAndNotFromUnrelatedOnes) {
  const int frames = 900;
  std::mt19937 random(5);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  // Expression 3 encodes the loudness (with noise), the others are noise.
  auto face = [&](const std::vector<float>& envelope, bool encodes) {
    motion::MotionClip clip = motion::ZeroMotionClip(frames);
    for (int t = 0; t < frames; ++t) {
      float* e = clip.expressions.data() + static_cast<size_t>(t) * motion::kNumExpressions;
      for (int k = 0; k < motion::kNumExpressions; ++k) e[k] = 0.2f * noise(random);
      if (encodes) e[3] += 2.0f * envelope[t];
    }
    return clip;
  };
  const std::vector<float> train_envelope = Envelope(frames, 11), test_envelope = Envelope(frames, 12);
  const motion::MotionClip train_clip = face(train_envelope, true);
  const std::vector<float> train_rms = FrameRms(ModulatedNoise(train_envelope, 13), frames);
  absl::StatusOr<MouthReadout> readout = MouthReadout::Fit({&train_clip}, {train_rms});
  ASSERT_TRUE(readout.ok()) << readout.status();

  const std::vector<float> test_rms = FrameRms(ModulatedNoise(test_envelope, 14), frames);
  EXPECT_GT(*PearsonR(readout->Apply(face(test_envelope, true)), test_rms), 0.9);
  EXPECT_LT(std::abs(*PearsonR(readout->Apply(face(test_envelope, false)), test_rms)), 0.2);
}

TEST(MouthReadoutTest, RefusesTooFewFramesAndMismatchedLengths) {
  const motion::MotionClip clip = motion::ZeroMotionClip(50);
  EXPECT_EQ(MouthReadout::Fit({&clip}, {std::vector<float>(50, 0.1f)}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(MouthReadout::Fit({&clip}, {std::vector<float>(49, 0.1f)}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Every upper-body joint moving along x with speed dips (motion beats) at
// `dips` seconds.
std::vector<float> BeatMotion(int frames, const std::vector<double>& dips) {
  std::vector<float> positions(static_cast<size_t>(frames) * kJoints * 3, 0.0f);
  double x = 0;
  for (int t = 0; t < frames; ++t) {
    const double time = static_cast<double>(t) / kFps;
    double speed = 1.0;
    for (double dip : dips) speed -= 0.8 * std::exp(-std::pow((time - dip) / 0.08, 2));
    x += speed / kFps;
    for (int joint = 0; joint < kJoints; ++joint) positions[(static_cast<size_t>(t) * kJoints + joint) * 3] = static_cast<float>(x);
  }
  return positions;
}

TEST(BeatAlignmentGainTest, BeatsOnTheOnsetsGainAndBeatsThatIgnoreThemDoNot) {
  const double seconds = 20;
  const int frames = static_cast<int>(seconds * kFps);
  // Irregular onsets (a regular train would align with its own shifts).
  std::mt19937 random(7);
  std::uniform_real_distribution<double> gap(0.6, 1.4);
  std::vector<double> onsets;
  for (double t = 2.5; t < seconds - 2.5; t += gap(random)) onsets.push_back(t);
  const std::vector<float> audio = testing::ClickTrack(seconds, onsets);
  const std::vector<float> mean_velocity(kJoints, 1.0f);
  BeatConsistencyOptions options;
  options.velocity_threshold = 0.0;

  std::optional<BeatAlignment> aligned = BeatAlignmentGain(BeatMotion(frames, onsets), frames, audio, mean_velocity, options);
  ASSERT_TRUE(aligned.has_value());
  EXPECT_GT(aligned->bc, 0.9);
  EXPECT_GT(aligned->gain, 0.2);
  EXPECT_NEAR(aligned->gain, aligned->bc - aligned->shifted_bc, 1e-12);

  // Beats as dense but on their own irregular clock.
  std::vector<double> other;
  std::uniform_real_distribution<double> other_gap(0.6, 1.4);
  std::mt19937 other_random(99);
  for (double t = 2.2; t < seconds - 2.5; t += other_gap(other_random)) other.push_back(t);
  std::optional<BeatAlignment> ignoring = BeatAlignmentGain(BeatMotion(frames, other), frames, audio, mean_velocity, options);
  ASSERT_TRUE(ignoring.has_value());
  EXPECT_LT(std::abs(ignoring->gain), 0.12);
}

TEST(JitterTest, ASineScoresItsAngularFrequencyAndTokenRateWobbleRaisesJitterAndBandPower) {
  const int frames = 900;
  const int wrist = 20;
  const std::vector<float> smooth = Track(frames, wrist, [](double t) { return 0.2 * std::sin(2 * M_PI * 1.0 * t); });
  const std::vector<int> joints = {wrist};
  std::optional<double> jitter = Jitter(smooth, frames, joints, kFps);
  ASSERT_TRUE(jitter.has_value());
  EXPECT_NEAR(*jitter, 2 * M_PI * 1.0, 0.1);
  std::optional<double> share = WristBandPowerShare(smooth, frames, kFps);
  ASSERT_TRUE(share.has_value());
  EXPECT_LT(*share, 0.01);

  // The same motion with a 7.5 Hz wobble of 1 cm: its velocity amplitude is
  // 0.37 of the sine's, so 12 % of the power.
  const std::vector<float> wobbly = Track(frames, wrist, [](double t) {
    return 0.2 * std::sin(2 * M_PI * 1.0 * t) + 0.01 * std::sin(2 * M_PI * 7.5 * t);
  });
  EXPECT_GT(*Jitter(wobbly, frames, joints, kFps), 1.5 * *jitter);
  EXPECT_NEAR(*WristBandPowerShare(wobbly, frames, kFps), 0.12, 0.03);
  EXPECT_FALSE(Jitter(Track(frames, wrist, [](double) { return 0.1; }), frames, joints, kFps).has_value());
}

TEST(SilenceTest, FindsLongQuietRunsPastTheirSettlingTimeAndSpeech) {
  std::vector<float> rms(100, 0.1f);
  for (int t = 10; t < 15; ++t) rms[t] = 0.0f;  // Too short.
  for (int t = 40; t < 80; ++t) rms[t] = 0.001f;
  const std::vector<uint8_t> silence = LongSilenceFrames(rms, 0.01f, 30, 10);
  for (int t = 0; t < 100; ++t) EXPECT_EQ(silence[t], t >= 50 && t < 80 ? 1 : 0) << t;
  const std::vector<uint8_t> speech = SpeechFrames(rms, 0.01f);
  EXPECT_EQ(speech[12], 0);
  EXPECT_EQ(speech[20], 1);
  EXPECT_EQ(speech[60], 0);

  // Speed in the silence over speed in speech for a joint that stops.
  const int wrist = 20;
  const std::vector<float> positions =
      Track(100, wrist, [](double t) { return t < 40.0 / kFps ? t : t < 80.0 / kFps ? 40.0 / kFps : t - 40.0 / kFps; });
  EXPECT_NEAR(MeanJointSpeed(positions, 100, std::vector<int>{wrist}, kFps, silence), 0.0, 1e-6);
  EXPECT_NEAR(MeanJointSpeed(positions, 100, std::vector<int>{wrist}, kFps, speech), 1.0, 1e-3);
}

TEST(BandAccelerationRatioTest, KinksAtTheJoinsShowAndSmoothMotionScoresNearOne) {
  const int frames = 960;
  const int wrist = 20;
  std::vector<uint8_t> band(frames, 0);
  for (int join = 32; join < frames; join += 96) {
    for (int t = join; t < join + 8 && t < frames; ++t) band[t] = 1;
  }
  const std::vector<int> joints = {wrist};
  const std::vector<float> smooth = Track(frames, wrist, [](double t) { return 0.2 * std::sin(2 * M_PI * 0.8 * t); });
  std::optional<double> ratio = BandAccelerationRatio(smooth, frames, joints, kFps, band, 0, frames);
  ASSERT_TRUE(ratio.has_value());
  EXPECT_NEAR(*ratio, 1.0, 0.15);

  // A 3 cm step at each join, over about two frames.
  const std::vector<float> lurching = Track(frames, wrist, [](double t) {
    double x = 0.2 * std::sin(2 * M_PI * 0.8 * t);
    const double frame = t * kFps;
    for (int join = 32; join < 960; join += 96) x += 0.03 / (1 + std::exp(-2 * (frame - join - 3)));
    return x;
  });
  EXPECT_GT(*BandAccelerationRatio(lurching, frames, joints, kFps, band, 0, frames), 1.25);
}

}  // namespace
}  // namespace persona::train
