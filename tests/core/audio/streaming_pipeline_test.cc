// Done-when: streamed PCM (s16 and f32, random chunkings including odd byte
// splits) -> StreamingResampler -> StreamingFeatureExtractor equals the
// offline path (decode all, Resample, ComputeFeatures) to 1e-6.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "absl/strings/str_cat.h"
#include "core/audio/audio_file.h"
#include "core/audio/features.h"
#include "core/audio/pcm_decoder.h"
#include "core/audio/resampler.h"
#include "core/util/file_io.h"
#include "tests/core/audio/random_chunks.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::audio {
namespace {

// The payload of a RIFF/WAVE file's "data" chunk.
absl::string_view WavData(absl::string_view wav) {
  size_t position = 12;
  while (position + 8 <= wav.size()) {
    uint32_t size = 0;
    std::memcpy(&size, wav.data() + position + 4, 4);
    if (wav.substr(position, 4) == "data") return wav.substr(position + 8, size);
    position += 8 + size + (size & 1);
  }
  return {};
}

std::string EncodePcm(const std::vector<float>& x, PcmEncoding encoding) {
  std::string bytes;
  for (float v : x) {
    if (encoding == PcmEncoding::kF32le) {
      bytes.append(reinterpret_cast<const char*>(&v), 4);
    } else {
      const int16_t s = static_cast<int16_t>(std::lround(std::clamp(v, -1.0f, 32767.0f / 32768.0f) * 32768.0f));
      bytes.append(reinterpret_cast<const char*>(&s), 2);
    }
  }
  return bytes;
}

FrameFeatures Offline(const std::string& bytes, PcmEncoding encoding, int rate_hz) {
  PcmDecoder decoder(encoding, 1);
  std::vector<float> samples;
  EXPECT_THAT(decoder.Decode(bytes, &samples), persona::testing::IsOk());
  EXPECT_THAT(decoder.Finish(), persona::testing::IsOk());
  absl::StatusOr<std::vector<float>> resampled = Resample(samples, rate_hz, kSampleRateHz);
  EXPECT_TRUE(resampled.ok());
  absl::StatusOr<FrameFeatures> features = ComputeFeatures(*resampled);
  EXPECT_TRUE(features.ok());
  return *features;
}

FrameFeatures Streamed(const std::string& bytes, PcmEncoding encoding, int rate_hz, uint32_t seed) {
  PcmDecoder decoder(encoding, 1);
  auto resampler = StreamingResampler::Create(rate_hz, kSampleRateHz);
  EXPECT_TRUE(resampler.ok());
  StreamingFeatureExtractor extractor;
  std::vector<float> decoded, resampled;
  size_t position = 0;
  for (size_t n : RandomChunks(bytes.size(), 1, 6001, seed)) {  // Odd sizes split samples.
    decoded.clear();
    resampled.clear();
    EXPECT_THAT(decoder.Decode(absl::string_view(bytes).substr(position, n), &decoded), persona::testing::IsOk());
    EXPECT_THAT((*resampler)->Process(decoded, &resampled), persona::testing::IsOk());
    extractor.Push(resampled);
    position += n;
  }
  EXPECT_THAT(decoder.Finish(), persona::testing::IsOk());
  resampled.clear();
  EXPECT_THAT((*resampler)->Flush(&resampled), persona::testing::IsOk());
  extractor.Push(resampled);
  extractor.Finish();
  return extractor.RetainedFeatures();
}

double MaxDifference(const std::vector<float>& a, const std::vector<float>& b) {
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, static_cast<double>(std::abs(a[i] - b[i])));
  return worst;
}

void ExpectSame(const FrameFeatures& streamed, const FrameFeatures& offline, const std::string& what) {
  ASSERT_EQ(streamed.num_frames, offline.num_frames) << what;
  ASSERT_EQ(streamed.num_mel_frames, offline.num_mel_frames) << what;
  const double frame_error = MaxDifference(streamed.values, offline.values);
  const double mel_error = MaxDifference(streamed.mel_frames, offline.mel_frames);
  EXPECT_LE(frame_error, 1e-6) << what;
  EXPECT_LE(mel_error, 1e-6) << what;
  ::testing::Test::RecordProperty(what + "_max_error", absl::StrCat(std::max(frame_error, mel_error)));
}

TEST(StreamingPipelineTest, FixtureStreamedAt48kHzMatchesOffline) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_1_1.wav");
  PERSONA_ASSERT_OK_AND_ASSIGN(AudioBuffer audio, ReadAudioFile(path));
  // A client sending 48 kHz audio: the fixture's speech, upsampled.
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> client, Resample(audio.samples, 16000, 48000));
  for (PcmEncoding encoding : {PcmEncoding::kF32le, PcmEncoding::kS16le}) {
    const std::string bytes = EncodePcm(client, encoding);
    const FrameFeatures offline = Offline(bytes, encoding, 48000);
    EXPECT_EQ(offline.num_frames, 1923);
    for (uint32_t seed : {1u, 2u}) {
      ExpectSame(Streamed(bytes, encoding, 48000, seed), offline, PcmEncodingName(encoding));
    }
  }
}

TEST(StreamingPipelineTest, Pcm16FixtureDecodesLikeLibsndfileAndStreamsLikeOffline) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_2_2.wav");
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string wav, ReadFileToString(path));
  PERSONA_ASSERT_OK_AND_ASSIGN(AudioBuffer audio, ReadAudioFile(path));
  const std::string pcm(WavData(wav));
  ASSERT_EQ(pcm.size(), audio.samples.size() * 2);
  PcmDecoder decoder(PcmEncoding::kS16le, 1);
  std::vector<float> decoded;
  PERSONA_ASSERT_OK(decoder.Decode(pcm, &decoded));
  EXPECT_EQ(decoded, audio.samples) << "stream and file decode to identical floats";
  const FrameFeatures offline = Offline(pcm, PcmEncoding::kS16le, 16000);
  EXPECT_EQ(offline.num_frames, 1860);  // 62.0 s.
  ExpectSame(Streamed(pcm, PcmEncoding::kS16le, 16000, 3), offline, "s16_16k");
}

}  // namespace
}  // namespace persona::audio
