#include "core/audio/audio_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "core/audio/features.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::audio {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

AudioBuffer Sine(int rate_hz, int channels, double seconds, double freq_hz, float amplitude = 0.5f) {
  AudioBuffer audio;
  audio.sample_rate_hz = rate_hz;
  audio.num_channels = channels;
  const int64_t frames = std::llround(seconds * rate_hz);
  for (int64_t i = 0; i < frames; ++i) {
    for (int c = 0; c < channels; ++c) {
      audio.samples.push_back(amplitude * static_cast<float>(std::sin(2 * M_PI * freq_hz * i / rate_hz + c)));
    }
  }
  return audio;
}

// Zero crossings per second / 2 estimates a pure tone's frequency.
double EstimateFrequency(const std::vector<float>& x, int rate_hz) {
  int crossings = 0;
  for (size_t i = 1; i < x.size(); ++i) crossings += (x[i - 1] < 0) != (x[i] < 0);
  return crossings / 2.0 / (static_cast<double>(x.size()) / rate_hz);
}

TEST(AudioFileTest, ReadsTheFloat32Fixture) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_1_1.wav");
  PERSONA_ASSERT_OK_AND_ASSIGN(AudioBuffer audio, ReadAudioFile(path));
  EXPECT_EQ(audio.sample_rate_hz, 16000);
  EXPECT_EQ(audio.num_channels, 1);
  EXPECT_EQ(audio.samples.size(), 1025558u);
  EXPECT_EQ(NumMotionFrames(audio.num_frames()), 1923);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> mono, LoadMono16k(path));
  EXPECT_EQ(mono, audio.samples);  // Already 16 kHz mono: untouched.
}

TEST(AudioFileTest, ReadsThePcm16Fixture) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_2_2.wav");
  PERSONA_ASSERT_OK_AND_ASSIGN(AudioBuffer audio, ReadAudioFile(path));
  EXPECT_EQ(audio.sample_rate_hz, 16000);
  EXPECT_EQ(audio.num_channels, 1);
  EXPECT_EQ(audio.samples.size(), 992000u);  // 62.0 s.
  float peak = 0;
  for (float x : audio.samples) {
    peak = std::max(peak, std::abs(x));
    ASSERT_EQ(x * 32768.0f, std::round(x * 32768.0f)) << "PCM16 scaled by 1/32768";
  }
  EXPECT_GT(peak, 0.05f);
  EXPECT_LE(peak, 1.0f);
}

TEST(AudioFileTest, EncodesAndDecodesEveryFormat) {
  const AudioBuffer sine = Sine(16000, 1, 0.5, 440.0);
  for (AudioFileFormat format :
       {AudioFileFormat::kWavPcm16, AudioFileFormat::kWavFloat32, AudioFileFormat::kFlac, AudioFileFormat::kOggVorbis}) {
    PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, EncodeAudio(sine, format));
    PERSONA_ASSERT_OK_AND_ASSIGN(AudioBuffer back, ReadAudioBytes(bytes, "encoded"));
    EXPECT_EQ(back.sample_rate_hz, 16000);
    ASSERT_EQ(back.num_channels, 1);
    ASSERT_EQ(back.samples.size(), sine.samples.size()) << static_cast<int>(format);
    double worst = 0;
    for (size_t i = 0; i < sine.samples.size(); ++i) {
      worst = std::max(worst, static_cast<double>(std::abs(back.samples[i] - sine.samples[i])));
    }
    const double tolerance = format == AudioFileFormat::kWavFloat32 ? 0.0
                             : format == AudioFileFormat::kOggVorbis ? 0.1
                                                                     : 1.0 / 16384;
    EXPECT_LE(worst, tolerance) << static_cast<int>(format);
    EXPECT_NEAR(EstimateFrequency(back.samples, 16000), 440.0, 5.0);
  }
}

TEST(AudioFileTest, AFlacWithoutALengthInItsHeaderStillDecodes) {
  // Streaming encoders (ffmpeg to a pipe) cannot seek back to fill in
  // STREAMINFO's 36-bit total sample count and leave it 0, "unknown".
  const AudioBuffer sine = Sine(16000, 1, 1.0, 440.0);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, EncodeAudio(sine, AudioFileFormat::kFlac));
  ASSERT_EQ(bytes.substr(0, 4), "fLaC");
  // "fLaC", a 4-byte block header, then STREAMINFO: the count is the low
  // nibble of its byte 13 and its bytes 14..17.
  bytes[8 + 13] = static_cast<char>(bytes[8 + 13] & 0xf0);
  for (int i = 14; i < 18; ++i) bytes[8 + i] = '\0';
  PERSONA_ASSERT_OK_AND_ASSIGN(std::unique_ptr<AudioBytesReader> reader, AudioBytesReader::Open(bytes, "piped.flac"));
  EXPECT_FALSE(reader->duration_seconds().has_value()) << *reader->duration_seconds();
  std::vector<float> mono;
  size_t total = 0;
  do {
    ASSERT_THAT(reader->ReadMono(4096, &mono), IsOk());
    total += mono.size();
  } while (!mono.empty());
  EXPECT_EQ(total, sine.samples.size());
}

TEST(AudioFileTest, DownmixAveragesChannels) {
  AudioBuffer stereo;
  stereo.sample_rate_hz = 8000;
  stereo.num_channels = 2;
  stereo.samples = {0.5f, -0.25f, 1.0f, 0.0f};
  EXPECT_THAT(Downmix(stereo), ::testing::ElementsAre(0.125f, 0.5f));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, EncodeAudio(Sine(8000, 2, 0.25, 300.0), AudioFileFormat::kWavFloat32));
  PERSONA_ASSERT_OK_AND_ASSIGN(AudioBuffer back, ReadAudioBytes(bytes, "stereo.wav"));
  EXPECT_EQ(back.num_channels, 2);
  EXPECT_EQ(Downmix(back).size(), 2000u);
}

TEST(AudioFileTest, LoadMono16kResamplesAndDownmixes) {
  const std::string path = persona::testing::MakeTempDir("audio_load") + "/tone44k.flac";
  PERSONA_ASSERT_OK(WriteAudioFile(path, Sine(44100, 2, 1.0, 1000.0), AudioFileFormat::kFlac));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> mono, LoadMono16k(path));
  EXPECT_EQ(mono.size(), 16000u);
  EXPECT_NEAR(EstimateFrequency(mono, 16000), 1000.0, 5.0);
}

TEST(AudioFileTest, BadFilesAreErrorsNamingTheFile) {
  EXPECT_THAT(ReadAudioBytes("", "empty.wav"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("empty.wav")));
  EXPECT_THAT(ReadAudioBytes("this is not audio at all, just some text bytes", "text.wav"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("text.wav: not a readable audio file")));
  EXPECT_THAT(ReadAudioFile("/nonexistent/x.wav"), StatusIs(absl::StatusCode::kNotFound, HasSubstr("/nonexistent/x.wav")));

  // A valid WAV header with no samples.
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string one_sample, EncodeAudio(Sine(16000, 1, 1.0 / 16000, 100.0),
                                                                   AudioFileFormat::kWavPcm16));
  std::string header_only = one_sample.substr(0, 44);
  const uint32_t zero = 0, riff_size = 36;
  std::memcpy(&header_only[40], &zero, 4);
  std::memcpy(&header_only[4], &riff_size, 4);
  EXPECT_THAT(ReadAudioBytes(header_only, "silent.wav"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("silent.wav")));

  // An encoding libsndfile does not know (WAVE format tag 0x7777).
  std::string unknown_encoding = one_sample;
  unknown_encoding[20] = '\x77';
  unknown_encoding[21] = '\x77';
  EXPECT_THAT(ReadAudioBytes(unknown_encoding, "odd.wav"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("odd.wav: not a readable audio file")));

  AudioBuffer with_nan = Sine(16000, 1, 0.01, 100.0);
  with_nan.samples[17] = NAN;
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string nan_bytes, EncodeAudio(with_nan, AudioFileFormat::kWavFloat32));
  EXPECT_THAT(ReadAudioBytes(nan_bytes, "nan.wav"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("nan.wav: sample 17 of channel 0 is nan")));

  // Truncating a FLAC stream mid-frame.
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string flac, EncodeAudio(Sine(16000, 1, 1.0, 200.0), AudioFileFormat::kFlac));
  absl::StatusOr<AudioBuffer> cut = ReadAudioBytes(flac.substr(0, 30), "cut.flac");
  EXPECT_THAT(cut, StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cut.flac")));

  AudioBuffer empty;
  empty.sample_rate_hz = 16000;
  empty.num_channels = 1;
  EXPECT_THAT(EncodeAudio(empty, AudioFileFormat::kWavPcm16), StatusIs(absl::StatusCode::kInvalidArgument));
}

}  // namespace
}  // namespace persona::audio
