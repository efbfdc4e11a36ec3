#include "core/engine/audio_intake.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

// Interleaved s16le frames whose channels hold `left` and `right`.
std::string StereoS16(int frames, float left, float right) {
  std::string bytes;
  for (int i = 0; i < frames; ++i) {
    for (float value : {left, right}) {
      const int16_t sample = static_cast<int16_t>(std::lround(value * 32767.0f));
      bytes.append(reinterpret_cast<const char*>(&sample), sizeof(sample));
    }
  }
  return bytes;
}

TEST(AudioIntakeTest, RefusesAFormatOutsideTheLimits) {
  EXPECT_THAT(AudioIntake::Create({7000, audio::PcmEncoding::kS16le, 1}, 60).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio.sample_rate_hz 7000")));
  EXPECT_THAT(AudioIntake::Create({16000, audio::PcmEncoding::kS16le, 9}, 60).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio.num_channels 9")));
}

TEST(AudioIntakeTest, StereoPcmAtAnyRateBecomesMono16kHzWhateverTheSplit) {
  auto intake = AudioIntake::Create({48000, audio::PcmEncoding::kS16le, 2}, 60);
  ASSERT_THAT(intake.status(), IsOk());
  const std::string pcm = StereoS16(48000, 0.5f, 0.1f);  // One second.
  std::vector<float> out;
  // Odd splits cut frames and samples in half.
  for (size_t at = 0; at < pcm.size();) {
    const size_t size = std::min<size_t>(pcm.size() - at, 1001);
    ASSERT_THAT((*intake)->PushPcm(absl::string_view(pcm).substr(at, size), &out), IsOk());
    at += size;
  }
  ASSERT_THAT((*intake)->Finish(&out), IsOk());
  ASSERT_EQ(out.size(), 16000u) << "one second at 16 kHz";
  // The channels' mean, away from the resampler's edges.
  for (size_t i = 1000; i < 15000; i += 997) EXPECT_NEAR(out[i], 0.3f, 0.01f) << i;
}

TEST(AudioIntakeTest, RefusesNonFiniteSamples) {
  auto intake = AudioIntake::Create({16000, audio::PcmEncoding::kF32le, 1}, 60);
  ASSERT_THAT(intake.status(), IsOk());
  std::vector<float> out;
  const std::vector<float> samples = {0.1f, std::nanf(""), 0.2f};
  EXPECT_THAT((*intake)->PushMono(samples, &out), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("NaN")));
  const float inf = INFINITY;
  std::string bytes(sizeof(inf), '\0');
  std::memcpy(bytes.data(), &inf, sizeof(inf));
  EXPECT_THAT((*intake)->PushPcm(bytes, &out), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_TRUE(out.empty());
}

TEST(AudioIntakeTest, RefusesAudioPastTheStreamLimit) {
  auto intake = AudioIntake::Create({8000, audio::PcmEncoding::kF32le, 1},
                                    /*max_stream_audio_seconds=*/1.0);
  ASSERT_THAT(intake.status(), IsOk());
  std::vector<float> out;
  const std::vector<float> half_second(4000, 0.0f);
  ASSERT_THAT((*intake)->PushMono(half_second, &out), IsOk());
  ASSERT_THAT((*intake)->PushMono(half_second, &out), IsOk());
  EXPECT_THAT((*intake)->PushMono({0.0f}, &out),
              StatusIs(absl::StatusCode::kOutOfRange, HasSubstr("max_stream_audio_seconds")));
}

TEST(AudioIntakeTest, APartialTrailingFrameFailsTheFinish) {
  auto intake = AudioIntake::Create({16000, audio::PcmEncoding::kS16le, 1}, 60);
  ASSERT_THAT(intake.status(), IsOk());
  std::vector<float> out;
  ASSERT_THAT((*intake)->PushPcm("abc", &out), IsOk());
  EXPECT_THAT((*intake)->Finish(&out), StatusIs(absl::StatusCode::kInvalidArgument));
}

}  // namespace
}  // namespace persona::engine
