#include "core/engine/speech_timeline.h"

#include <cmath>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/time/clock.h"

#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

// `seconds` of a 220 Hz tone at `amplitude`, then as much silence.
std::vector<float> ToneThenSilence(double seconds, float amplitude) {
  const int n = static_cast<int>(seconds * audio::kSampleRateHz);
  std::vector<float> samples(2 * n, 0.0f);
  for (int i = 0; i < n; ++i) samples[i] = amplitude * std::sin(2 * M_PI * 220.0 * i / audio::kSampleRateHz);
  return samples;
}

TEST(SpeechTimelineTest, FramesFollowTheAudioAndFinishCompletesThem) {
  SpeechTimeline timeline;
  EXPECT_EQ(timeline.first_audio_time(), absl::InfinitePast());
  const absl::Time start = absl::FromUnixSeconds(1000);
  timeline.MarkAudioStarted(start);
  timeline.MarkAudioStarted(start + absl::Seconds(5));  // Only the first counts.
  timeline.Push(ToneThenSilence(0.5, 0.5f), start);
  EXPECT_EQ(timeline.first_audio_time(), start);
  EXPECT_LT(timeline.frames_ready(), 30) << "the last frame's analysis window reaches past the audio";
  EXPECT_GE(timeline.frames_ready(), 25) << "frames wait only for the extractor's look-ahead";
  EXPECT_FALSE(timeline.finished());
  timeline.Finish(start + absl::Seconds(1));
  EXPECT_TRUE(timeline.finished());
  EXPECT_EQ(timeline.frames_ready(), 30) << "round(30 D) frames for D seconds";
  EXPECT_DOUBLE_EQ(timeline.received_seconds(), 1.0);
  // The tone's RMS (amplitude / sqrt 2), then silence.
  EXPECT_NEAR(timeline.FrameRms(7), 0.5 / std::sqrt(2.0), 0.03);
  EXPECT_LT(timeline.FrameRms(25), 0.01);
}

TEST(SpeechTimelineTest, EachFrameIsStampedWithTheArrivalOfTheAudioThatCompletesIt) {
  SpeechTimeline timeline;
  const std::vector<float> audio = ToneThenSilence(0.5, 0.3f);
  const absl::Time first = absl::FromUnixSeconds(1000), second = first + absl::Seconds(2);
  const absl::Time end = second + absl::Seconds(3);
  timeline.Push(absl::MakeConstSpan(audio).subspan(0, 8000), first);
  timeline.Push(absl::MakeConstSpan(audio).subspan(8000), second);
  timeline.Finish(end);
  EXPECT_EQ(timeline.FrameCompletedAt(3), first);
  EXPECT_EQ(timeline.FrameCompletedAt(14), first) << "frame 14 ends at sample 8000";
  EXPECT_EQ(timeline.FrameCompletedAt(15), second);
  EXPECT_EQ(timeline.FrameCompletedAt(29), second);
}

TEST(SpeechTimelineTest, WindowsReadTheSameRowsHoweverTheAudioWasChunked) {
  const std::vector<float> audio = ToneThenSilence(1.0, 0.4f);
  SpeechTimeline whole, pieces;
  const absl::Time now = absl::Now();
  whole.Push(audio, now);
  for (size_t at = 0; at < audio.size(); at += 37) {
    pieces.Push(absl::MakeConstSpan(audio).subspan(at, std::min<size_t>(37, audio.size() - at)), now);
  }
  whole.Finish(now);
  pieces.Finish(now);
  for (int64_t start : {-20, 0, 40}) {
    std::vector<float> a, b, mel_a, mel_b;
    ASSERT_THAT(whole.CopyWindow(start, 32, &a, &mel_a), IsOk());
    ASSERT_THAT(pieces.CopyWindow(start, 32, &b, &mel_b), IsOk());
    EXPECT_EQ(a, b) << start;
    EXPECT_EQ(mel_a, mel_b) << start;
    EXPECT_EQ(a.size(), 32u * audio::kFrameFeatureDims);
    EXPECT_EQ(mel_a.size(), static_cast<size_t>(32 * 100 / 30) * audio::kNumMels);
  }
}

TEST(SpeechTimelineTest, PrerollAndPaddingReadAsTheStreamsSilence) {
  SpeechTimeline timeline;
  timeline.Push(ToneThenSilence(0.5, 0.4f), absl::Now());
  timeline.Finish(absl::Now());
  std::vector<float> window;
  ASSERT_THAT(timeline.CopyWindow(-10, 60, &window, nullptr), IsOk());
  const auto row = [&](int i) {
    return std::vector<float>(window.begin() + i * audio::kFrameFeatureDims,
                              window.begin() + (i + 1) * audio::kFrameFeatureDims);
  };
  // Rows 0..9 are pre-roll and rows 40.. lie past the 30 real frames: the
  // same silent row.
  EXPECT_EQ(row(0), row(9));
  EXPECT_EQ(row(0), row(45));
  EXPECT_NE(row(0), row(15)) << "a frame of the tone";
}

TEST(SpeechTimelineTest, DiscardedRowsAreAnErrorAndDeliveredFramesFreeTheirRms) {
  SpeechTimeline timeline;
  timeline.Push(ToneThenSilence(1.0, 0.4f), absl::Now());
  timeline.DiscardFeaturesBefore(20);
  std::vector<float> window;
  EXPECT_THAT(timeline.CopyWindow(10, 16, &window, nullptr),
              StatusIs(absl::StatusCode::kInternal, HasSubstr("already discarded")));
  EXPECT_THAT(timeline.CopyWindow(20, 8, &window, nullptr), IsOk());
  const float rms = timeline.FrameRms(5);
  EXPECT_GT(rms, 0.1f);
  timeline.ReleaseFramesBefore(10);
  EXPECT_EQ(timeline.FrameRms(5), 0.0f) << "released";
  EXPECT_GT(timeline.FrameRms(12), 0.1f);
  EXPECT_GT(timeline.RetainedBytes(), 0u);
  timeline.Clear();
  EXPECT_EQ(timeline.RetainedBytes(), 0u);
}

}  // namespace
}  // namespace persona::engine
