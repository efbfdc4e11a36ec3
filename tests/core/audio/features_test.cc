#include "core/audio/features.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/audio/audio_file.h"
#include "core/util/file_io.h"
#include "tests/core/audio/random_chunks.h"
#include "tests/core/numpy_runner.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::audio {
namespace {

using ::persona::testing::StatusIs;

std::vector<float> Speechish(int64_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> noise(-1.0f, 1.0f);
  std::vector<float> x(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / kSampleRateHz;
    const double envelope = std::max(0.0, std::sin(2 * M_PI * 3.0 * t));  // Syllables at 3 Hz.
    x[i] = static_cast<float>(envelope * (0.3 * std::sin(2 * M_PI * 180 * t) + 0.1 * std::sin(2 * M_PI * 2500 * t)) +
                              0.01 * noise(rng));
  }
  return x;
}

// Runs the extractor over `x` in random chunks of up to `max_chunk` samples.
FrameFeatures Stream(const std::vector<float>& x, size_t max_chunk, uint32_t seed) {
  StreamingFeatureExtractor extractor;
  size_t position = 0;
  for (size_t n : RandomChunks(x.size(), 0, max_chunk, seed)) {
    extractor.Push(absl::MakeConstSpan(x).subspan(position, n));
    position += n;
    // Features are final when ready: never more than the audio allows.
    EXPECT_LE(extractor.num_frames_ready(), NumMotionFrames(static_cast<int64_t>(position)));
  }
  extractor.Finish();
  return extractor.RetainedFeatures();
}

TEST(FeaturesTest, MotionFrameCountRoundsThirtyPerSecond) {
  EXPECT_EQ(NumMotionFrames(1025558), 1923);  // The 64.1 s fixture.
  EXPECT_EQ(NumMotionFrames(16000), 30);
  EXPECT_EQ(NumMotionFrames(16000 * 3600), 108000);
  EXPECT_EQ(NumMotionFrames(0), 0);
  EXPECT_EQ(NumMotionFrames(266), 0);  // 0.499 frames.
  EXPECT_EQ(NumMotionFrames(267), 1);  // 0.50 frames rounds up.
  EXPECT_EQ(NumMotionFrames(8000), 15);
}

TEST(FeaturesTest, FrameSpansAreSampleExactWithoutDrift) {
  EXPECT_EQ(MotionFrameStartSample(0), 0);
  EXPECT_EQ(MotionFrameStartSample(1), 534);  // ceil(533.33).
  EXPECT_EQ(MotionFrameStartSample(3), 1600);
  EXPECT_EQ(MotionFrameStartSample(1923), 1025600);
  for (int64_t t = 0; t < 200000; t += 7) {
    const int64_t start = MotionFrameStartSample(t);
    EXPECT_GE(3 * start, 1600 * t);
    EXPECT_LT(3 * start - 1600 * t, 3) << "within one sample of t * 533.33";
    const int64_t span = MotionFrameStartSample(t + 1) - start;
    EXPECT_TRUE(span == 533 || span == 534) << t;
  }
}

TEST(FeaturesTest, EveryMotionFrameOwnsThreeOrFourMelRows) {
  for (int64_t t = 0; t < 3000; ++t) {
    const int64_t first = FirstMelFrameOf(t), end = FirstMelFrameOf(t + 1);
    EXPECT_TRUE(end - first == 3 || end - first == 4) << t;
    for (int64_t n = first; n < end; ++n) {
      EXPECT_EQ(MotionFrameOfMelFrame(n), t);
      // The row's centre lies in the frame's sample span.
      EXPECT_GE(n * kHopSamples, MotionFrameStartSample(t));
      EXPECT_LT(n * kHopSamples, MotionFrameStartSample(t + 1));
    }
  }
}

TEST(FeaturesTest, MelFilterbankHasSlaneyShape) {
  const std::vector<float>& filters = MelFilterbank();
  ASSERT_EQ(filters.size(), static_cast<size_t>(kNumMels * kNumFftBins));
  int previous_peak = -1;
  for (int m = 0; m < kNumMels; ++m) {
    const float* row = &filters[m * kNumFftBins];
    const int peak = static_cast<int>(std::max_element(row, row + kNumFftBins) - row);
    EXPECT_GT(row[peak], 0.0f) << m;
    EXPECT_GE(peak, previous_peak) << "centres increase";
    previous_peak = peak;
    for (int k = 0; k < kNumFftBins; ++k) EXPECT_GE(row[k], 0.0f);
  }
  // Slaney normalisation: narrow low bands are taller than wide high ones.
  EXPECT_GT(*std::max_element(filters.begin(), filters.begin() + kNumFftBins),
            *std::max_element(filters.end() - kNumFftBins, filters.end()));
}

TEST(FeaturesTest, StreamingEqualsOfflineBitForBit) {
  const std::vector<float> x = Speechish(16000 * 3 + 123, 1);
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures offline, ComputeFeatures(x));
  EXPECT_EQ(offline.num_frames, NumMotionFrames(static_cast<int64_t>(x.size())));
  EXPECT_EQ(offline.num_mel_frames, NumMelFrames(static_cast<int64_t>(x.size())));
  for (size_t max_chunk : {size_t{1}, size_t{7}, size_t{160}, size_t{533}, size_t{4096}, size_t{100000}}) {
    const FrameFeatures streamed = Stream(x, max_chunk, static_cast<uint32_t>(max_chunk));
    EXPECT_EQ(streamed.num_frames, offline.num_frames);
    EXPECT_EQ(streamed.values, offline.values) << "max chunk " << max_chunk;
    EXPECT_EQ(streamed.mel_frames, offline.mel_frames) << "max chunk " << max_chunk;
  }
}

TEST(FeaturesTest, FinishCompletesTheTailForAnyLength) {
  for (int64_t n : {0, 1, 199, 200, 266, 267, 533, 534, 1000, 1600, 16000, 16001, 16266, 16267}) {
    StreamingFeatureExtractor extractor;
    const std::vector<float> x = Speechish(n, 3);
    extractor.Push(x);
    EXPECT_LE(extractor.num_frames_ready(), NumMotionFrames(n));
    extractor.Finish();
    EXPECT_EQ(extractor.num_frames_ready(), NumMotionFrames(n)) << n;
    EXPECT_EQ(extractor.num_mel_frames_ready(), NumMelFrames(n)) << n;
    EXPECT_GE(extractor.num_mel_frames_ready(), FirstMelFrameOf(NumMotionFrames(n)));
    extractor.Push(x);  // Ignored after Finish.
    EXPECT_EQ(extractor.num_frames_ready(), NumMotionFrames(n));
  }
}

TEST(FeaturesTest, FramesBecomeReadySoonAfterTheirAudio) {
  StreamingFeatureExtractor extractor;
  const std::vector<float> x = Speechish(16000, 4);
  for (size_t i = 0; i < x.size(); i += 160) {
    extractor.Push(absl::MakeConstSpan(x).subspan(i, 160));
    const int64_t received = static_cast<int64_t>(i + 160);
    // A frame waits for its last mel window: at most 200 + 160 samples past
    // its span, i.e. under one motion frame of latency.
    const int64_t complete = received * 3 / 1600;
    EXPECT_GE(extractor.num_frames_ready(), std::max<int64_t>(0, complete - 1)) << received;
  }
}

TEST(FeaturesTest, DiscardingKeepsIndicesAbsolute) {
  const std::vector<float> x = Speechish(16000 * 2, 5);
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures offline, ComputeFeatures(x));
  StreamingFeatureExtractor extractor;
  for (size_t i = 0; i < x.size(); i += 1000) {
    extractor.Push(absl::MakeConstSpan(x).subspan(i, std::min<size_t>(1000, x.size() - i)));
    extractor.DiscardFramesBefore(extractor.num_frames_ready() - 2);
    extractor.DiscardMelFramesBefore(extractor.num_mel_frames_ready() - 5);
    EXPECT_LE(extractor.frame_features().size(), 2u * kFrameFeatureDims);
    EXPECT_LE(extractor.mel_frames().size(), 5u * kNumMels);
  }
  extractor.Finish();
  const int64_t last = extractor.num_frames_ready() - 1;
  ASSERT_NE(extractor.Frame(last), nullptr);
  EXPECT_EQ(extractor.Frame(0), nullptr);
  EXPECT_TRUE(std::equal(extractor.Frame(last), extractor.Frame(last) + kFrameFeatureDims, offline.Frame(last)));
  EXPECT_GT(extractor.first_retained_frame(), 0);
  EXPECT_EQ(extractor.Frame(extractor.first_retained_frame() - 1), nullptr);
  const int64_t last_mel = extractor.num_mel_frames_ready() - 1;
  ASSERT_NE(extractor.MelFrame(last_mel), nullptr);
  EXPECT_TRUE(std::equal(extractor.MelFrame(last_mel), extractor.MelFrame(last_mel) + kNumMels,
                         offline.MelFrame(last_mel)));
}

TEST(FeaturesTest, AnExtractorResumedAtAFrameComputesTheOriginalsFeaturesFromThere) {
  // Loud first, then quieter: the running maximum (the log-mel floor) and
  // the spectral flux both carry over the resume point.
  std::vector<float> x = Speechish(16000 * 3 + 77, 8);
  for (size_t i = 16000; i < x.size(); ++i) x[i] *= 0.02f;
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures offline, ComputeFeatures(x));
  for (int64_t frame : {int64_t{0}, int64_t{1}, int64_t{29}, int64_t{31}, int64_t{47}, int64_t{80}}) {
    StreamingFeatureExtractor original;
    original.Push(absl::MakeConstSpan(x).subspan(0, static_cast<size_t>(MotionFrameStartSample(frame + 3))));
    PERSONA_ASSERT_OK_AND_ASSIGN(FeatureResumePoint point, original.ResumePointAt(frame));
    StreamingFeatureExtractor resumed(point);
    const int64_t first = ResumeSample(frame);
    EXPECT_EQ(resumed.total_samples(), first);
    std::mt19937 rng(static_cast<uint32_t>(frame));
    std::uniform_int_distribution<int64_t> chunk(1, 900);
    for (int64_t i = first; i < static_cast<int64_t>(x.size());) {
      const int64_t n = std::min<int64_t>(chunk(rng), static_cast<int64_t>(x.size()) - i);
      resumed.Push(absl::MakeConstSpan(x).subspan(static_cast<size_t>(i), static_cast<size_t>(n)));
      i += n;
    }
    resumed.Finish();
    ASSERT_EQ(resumed.num_frames_ready(), offline.num_frames) << frame;
    EXPECT_EQ(resumed.first_retained_frame(), frame);
    for (int64_t t = frame; t < offline.num_frames; ++t) {
      ASSERT_TRUE(std::equal(resumed.Frame(t), resumed.Frame(t) + kFrameFeatureDims, offline.Frame(t)))
          << "frame " << t << " resumed at " << frame;
    }
    EXPECT_EQ(resumed.SilenceFeaturesAt(offline.num_frames - 1), [&] {
      StreamingFeatureExtractor whole;
      whole.Push(x);
      whole.Finish();
      return whole.SilenceFeaturesAt(offline.num_frames - 1);
    }());
  }
}

TEST(FeaturesTest, AResumePointNeedsTheFrameBeforeIt) {
  const std::vector<float> x = Speechish(16000, 9);
  StreamingFeatureExtractor extractor;
  extractor.Push(x);
  EXPECT_TRUE(extractor.ResumePointAt(0).ok());
  EXPECT_TRUE(extractor.ResumePointAt(extractor.num_frames_ready()).ok());
  EXPECT_THAT(extractor.ResumePointAt(extractor.num_frames_ready() + 1).status(),
              StatusIs(absl::StatusCode::kFailedPrecondition));
  extractor.DiscardFramesBefore(10);
  EXPECT_THAT(extractor.ResumePointAt(10).status(), StatusIs(absl::StatusCode::kFailedPrecondition));
  EXPECT_TRUE(extractor.ResumePointAt(11).ok());
}

TEST(FeaturesTest, SilenceFeaturesSitAtTheStreamsOwnFloorNotAtDigitalSilenceFromTheStart) {
  StreamingFeatureExtractor extractor;
  // Before any audio: digital silence's own floor, (-10 + 4) / 4.
  std::vector<float> before = extractor.SilenceFeaturesAt(0);
  ASSERT_EQ(before.size(), static_cast<size_t>(kFrameFeatureDims));
  EXPECT_FLOAT_EQ(before[0], -1.5f);
  // After speech, a digital pause gets the in-stream floor (running max - 8),
  // and SilenceFeaturesAt gives exactly what such a pause's frames hold.
  std::vector<float> audio = Speechish(kSampleRateHz, 4);
  audio.resize(audio.size() + kSampleRateHz, 0.0f);
  extractor.Push(audio);
  extractor.Finish();
  const int64_t pause_frame = extractor.num_frames_ready() - 5;
  const std::vector<float> floor = extractor.SilenceFeaturesAt(pause_frame);
  const float* pause = extractor.Frame(pause_frame);
  for (int m = 0; m < kNumMels; ++m) EXPECT_FLOAT_EQ(floor[m], pause[m]) << m;
  EXPECT_GT(floor[0], -1.0f);
  EXPECT_EQ(floor[kOnsetFeature], 0.0f);
  EXPECT_EQ(floor[kRmsFeature], 0.0f);
  // Past the last frame it stays at the last frame's floor.
  EXPECT_EQ(extractor.SilenceFeaturesAt(extractor.num_frames_ready() + 100), extractor.SilenceFeaturesAt(
                                                                                extractor.num_frames_ready() - 1));
}

TEST(FeaturesTest, RmsAndLogMelOfKnownSignals) {
  // A 0.5-amplitude 1 kHz sine: RMS 0.5 / sqrt(2) in every full frame, and
  // the loudest mel band is the one around 1 kHz.
  std::vector<float> sine(16000);
  for (size_t i = 0; i < sine.size(); ++i) sine[i] = 0.5f * static_cast<float>(std::sin(2 * M_PI * 1000.0 * i / 16000));
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures tone, ComputeFeatures(sine));
  ASSERT_EQ(tone.num_frames, 30);
  for (int t = 1; t < 29; ++t) EXPECT_NEAR(tone.Frame(t)[kRmsFeature], 0.5 / std::sqrt(2.0), 2e-3) << t;
  const float* row = tone.Frame(15);
  const int loudest = static_cast<int>(std::max_element(row, row + kNumMels) - row);
  const std::vector<float>& filters = MelFilterbank();
  EXPECT_GT(filters[loudest * kNumFftBins + 25], 0.0f) << "bin 25 = 1 kHz lies in band " << loudest;
  // Silence: RMS 0, every band at the log floor (log10(1e-10) + 4) / 4.
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures silence, ComputeFeatures(std::vector<float>(8000, 0.0f)));
  for (int t = 0; t < silence.num_frames; ++t) {
    EXPECT_EQ(silence.Frame(t)[kRmsFeature], 0.0f);
    EXPECT_EQ(silence.Frame(t)[kOnsetFeature], 0.0f);
    for (int m = 0; m < kNumMels; ++m) EXPECT_FLOAT_EQ(silence.Frame(t)[m], -1.5f);
  }
}

TEST(FeaturesTest, OnsetStrengthPeaksWhereSoundStarts) {
  std::vector<float> x(32000, 0.0f);
  for (size_t i = 16000; i < x.size(); ++i) x[i] = 0.3f * static_cast<float>(std::sin(2 * M_PI * 440.0 * i / 16000));
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures features, ComputeFeatures(x));
  int peak = 0;
  for (int t = 0; t < features.num_frames; ++t) {
    if (features.Frame(t)[kOnsetFeature] > features.Frame(peak)[kOnsetFeature]) peak = t;
  }
  EXPECT_NEAR(peak, 30, 1);  // The tone starts at 1.0 s = frame 30.
  EXPECT_GT(features.Frame(peak)[kOnsetFeature], 0.5f);
  EXPECT_LT(features.Frame(60 - 5)[kOnsetFeature], 0.05f) << "steady tone: no flux";
}

TEST(FeaturesTest, RejectsNonFiniteSamples) {
  std::vector<float> x(1000, 0.1f);
  x[500] = NAN;
  EXPECT_THAT(ComputeFeatures(x), StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("sample 500")));
}

TEST(FeaturesTest, MatchesANumpyImplementationOfTheWhisperFrontEnd) {
  PERSONA_REQUIRE_NUMPY();
  const std::string dir = persona::testing::MakeTempDir("features_numpy");
  const std::vector<float> x = Speechish(12345, 6);
  PERSONA_ASSERT_OK(WriteStringToFile(dir + "/x.f32", std::string(reinterpret_cast<const char*>(x.data()), x.size() * 4)));
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures features, ComputeFeatures(x));
  // librosa.filters.mel(sr=16000, n_fft=400, n_mels=80) (slaney) and the
  // Whisper log-mel, re-derived in numpy with zero padding and a running max.
  const auto result = persona::testing::RunNumpy(R"(
import sys, numpy as np
x = np.fromfile(sys.argv[1] + '/x.f32', dtype='<f4').astype(np.float64)
rows = int(sys.argv[2])
sr, n_fft, hop = 16000, 400, 160
f_sp, min_log_hz, logstep = 200.0 / 3, 1000.0, np.log(6.4) / 27.0
min_log_mel = min_log_hz / f_sp
def hz_to_mel(f):
    f = np.asarray(f, dtype=np.float64)
    return np.where(f >= min_log_hz, min_log_mel + np.log(np.maximum(f, 1e-10) / min_log_hz) / logstep, f / f_sp)
def mel_to_hz(m):
    return np.where(m >= min_log_mel, min_log_hz * np.exp(logstep * (m - min_log_mel)), f_sp * m)
fft_freqs = np.linspace(0, sr / 2, 1 + n_fft // 2)
mel_f = mel_to_hz(np.linspace(hz_to_mel(0.0), hz_to_mel(sr / 2.0), 82))
fdiff = np.diff(mel_f)
ramps = mel_f[:, None] - fft_freqs[None, :]
W = np.maximum(0, np.minimum(-ramps[:-2] / fdiff[:-1, None], ramps[2:] / fdiff[1:, None]))
W *= (2.0 / (mel_f[2:] - mel_f[:-2]))[:, None]
W.astype('<f4').tofile(sys.argv[1] + '/filters.f32')
window = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n_fft) / n_fft)
padded = np.concatenate([np.zeros(200), x, np.zeros(rows * hop + 400)])
frames = np.stack([padded[n * hop:n * hop + n_fft] for n in range(rows)])
power = np.abs(np.fft.rfft(frames * window, axis=1)) ** 2
log_spec = np.log10(np.maximum(power @ W.T, 1e-10))
floor = np.maximum.accumulate(log_spec.max(axis=1)) - 8.0
((np.maximum(log_spec, floor[:, None]) + 4.0) / 4.0).astype('<f4').tofile(sys.argv[1] + '/logmel.f32')
)",
                                                 {dir, std::to_string(features.num_mel_frames)});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string filters_bytes, ReadFileToString(dir + "/filters.f32"));
  ASSERT_EQ(filters_bytes.size(), MelFilterbank().size() * 4);
  const float* reference_filters = reinterpret_cast<const float*>(filters_bytes.data());
  double worst_filter = 0;
  for (size_t i = 0; i < MelFilterbank().size(); ++i) {
    worst_filter = std::max(worst_filter, static_cast<double>(std::abs(MelFilterbank()[i] - reference_filters[i])));
  }
  EXPECT_LT(worst_filter, 1e-7);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string logmel_bytes, ReadFileToString(dir + "/logmel.f32"));
  ASSERT_EQ(logmel_bytes.size(), features.mel_frames.size() * 4);
  const float* reference = reinterpret_cast<const float*>(logmel_bytes.data());
  double worst = 0;
  for (size_t i = 0; i < features.mel_frames.size(); ++i) {
    worst = std::max(worst, static_cast<double>(std::abs(features.mel_frames[i] - reference[i])));
  }
  EXPECT_LT(worst, 1e-4);
}

TEST(FeaturesTest, RealFixtureGivesOneFeatureRowPerMotionFrame) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_1_1.wav");
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> x, LoadMono16k(path));
  PERSONA_ASSERT_OK_AND_ASSIGN(FrameFeatures features, ComputeFeatures(x));
  EXPECT_EQ(features.num_frames, 1923);
  EXPECT_EQ(features.values.size(), 1923u * kFrameFeatureDims);
  for (float v : features.values) ASSERT_TRUE(std::isfinite(v));
}

}  // namespace
}  // namespace persona::audio
