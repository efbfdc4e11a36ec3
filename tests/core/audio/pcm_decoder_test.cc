#include "core/audio/pcm_decoder.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "tests/core/audio/random_chunks.h"
#include "tests/testing/status_matchers.h"

namespace persona::audio {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

std::string S16Bytes(const std::vector<int16_t>& samples) {
  return std::string(reinterpret_cast<const char*>(samples.data()), samples.size() * 2);
}

std::string F32Bytes(const std::vector<float>& samples) {
  return std::string(reinterpret_cast<const char*>(samples.data()), samples.size() * 4);
}

// Decodes `bytes` in random chunks of 0..max_chunk bytes.
std::vector<float> DecodeInChunks(PcmDecoder& decoder, const std::string& bytes, size_t max_chunk, uint32_t seed) {
  std::vector<float> out;
  size_t position = 0;
  for (size_t n : RandomChunks(bytes.size(), 0, max_chunk, seed)) {
    EXPECT_THAT(decoder.Decode(absl::string_view(bytes).substr(position, n), &out), persona::testing::IsOk());
    position += n;
  }
  return out;
}

TEST(PcmDecoderTest, S16ScalesLikeLibsndfile) {
  PcmDecoder decoder(PcmEncoding::kS16le, 1);
  std::vector<float> out;
  PERSONA_ASSERT_OK(decoder.Decode(S16Bytes({0, 16384, -32768, 32767, -1}), &out));
  EXPECT_THAT(out, ::testing::ElementsAre(0.0f, 0.5f, -1.0f, 32767.0f / 32768.0f, -1.0f / 32768.0f));
  PERSONA_EXPECT_OK(decoder.Finish());
}

TEST(PcmDecoderTest, AnyChunkingIncludingOddByteSplitsGivesTheSameSamples) {
  std::mt19937 rng(9);
  std::uniform_int_distribution<int> value(-32768, 32767);
  std::vector<int16_t> s16(5001);
  for (int16_t& v : s16) v = static_cast<int16_t>(value(rng));
  std::vector<float> f32(3001);
  for (float& v : f32) v = static_cast<float>(value(rng)) / 40000.0f;
  for (int channels : {1, 2, 3}) {
    for (PcmEncoding encoding : {PcmEncoding::kS16le, PcmEncoding::kF32le}) {
      std::string bytes = encoding == PcmEncoding::kS16le ? S16Bytes(s16) : F32Bytes(f32);
      const size_t frame_bytes = (encoding == PcmEncoding::kS16le ? 2 : 4) * channels;
      bytes.resize(bytes.size() / frame_bytes * frame_bytes);
      PcmDecoder whole(encoding, channels);
      std::vector<float> expected;
      PERSONA_ASSERT_OK(whole.Decode(bytes, &expected));
      EXPECT_EQ(expected.size(), bytes.size() / frame_bytes);
      for (size_t max_chunk : {size_t{1}, size_t{3}, size_t{7}, size_t{1000}}) {
        PcmDecoder decoder(encoding, channels);
        EXPECT_EQ(DecodeInChunks(decoder, bytes, max_chunk, static_cast<uint32_t>(max_chunk)), expected);
        EXPECT_EQ(decoder.bytes_pending(), 0);
        PERSONA_EXPECT_OK(decoder.Finish());
      }
    }
  }
}

TEST(PcmDecoderTest, DownmixesInterleavedChannels) {
  PcmDecoder decoder(PcmEncoding::kF32le, 2);
  std::vector<float> out;
  PERSONA_ASSERT_OK(decoder.Decode(F32Bytes({0.5f, -0.25f, 1.0f, 0.0f}), &out));
  EXPECT_THAT(out, ::testing::ElementsAre(0.125f, 0.5f));
}

TEST(PcmDecoderTest, HoldsPartialFramesAndReportsThemAtFinish) {
  PcmDecoder decoder(PcmEncoding::kS16le, 1, "stream-7");
  std::vector<float> out;
  PERSONA_ASSERT_OK(decoder.Decode(std::string("\x00\x40\x01", 3), &out));
  EXPECT_EQ(out.size(), 1u);
  EXPECT_EQ(decoder.bytes_pending(), 1);
  EXPECT_THAT(decoder.Finish(), StatusIs(absl::StatusCode::kInvalidArgument,
                                         HasSubstr("stream-7: s16le stream ended with 1 byte(s) of a partial frame")));
  EXPECT_EQ(decoder.bytes_pending(), 0);  // Finish starts a new stream.
  PERSONA_EXPECT_OK(decoder.Finish());
}

TEST(PcmDecoderTest, NanAndInfAreRejectedWithoutChangingState) {
  PcmDecoder decoder(PcmEncoding::kF32le, 1, "mic");
  std::vector<float> out;
  PERSONA_ASSERT_OK(decoder.Decode(F32Bytes({0.25f}).substr(0, 3), &out));
  EXPECT_TRUE(out.empty());
  const std::string bad = F32Bytes({0.25f}).substr(3) + F32Bytes({0.5f, NAN});
  EXPECT_THAT(decoder.Decode(bad, &out),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("mic: f32le sample 2 is nan")));
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(decoder.bytes_pending(), 3);
  // The stream can continue with valid data from where it was.
  PERSONA_ASSERT_OK(decoder.Decode(F32Bytes({0.25f}).substr(3) + F32Bytes({0.5f}), &out));
  EXPECT_THAT(out, ::testing::ElementsAre(0.25f, 0.5f));
  EXPECT_THAT(decoder.Decode(F32Bytes({-INFINITY}), &out),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("sample 2 is -inf")));
  EXPECT_EQ(out.size(), 2u);
}

TEST(PcmDecoderTest, RejectsUnsupportedChannelCounts) {
  std::vector<float> out;
  for (int channels : {0, -1, 65}) {
    PcmDecoder decoder(PcmEncoding::kS16le, channels);
    EXPECT_THAT(decoder.Decode("abcd", &out), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("channel count")));
  }
}

}  // namespace
}  // namespace persona::audio
