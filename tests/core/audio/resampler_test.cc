#include "core/audio/resampler.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tests/core/audio/random_chunks.h"
#include "tests/testing/status_matchers.h"

namespace persona::audio {
namespace {

using ::persona::testing::StatusIs;

std::vector<float> Tone(int rate_hz, int64_t n, double freq_hz) {
  std::vector<float> x(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) x[i] = 0.5f * static_cast<float>(std::sin(2 * M_PI * freq_hz * i / rate_hz));
  return x;
}

int64_t Rounded(int64_t n, int in, int out) { return std::llround(static_cast<double>(n) * out / in); }

std::vector<float> StreamInChunks(int in, int out, const std::vector<float>& x, size_t max_chunk, uint32_t seed) {
  auto resampler = StreamingResampler::Create(in, out);
  EXPECT_TRUE(resampler.ok());
  std::vector<float> y;
  size_t position = 0;
  for (size_t n : RandomChunks(x.size(), 0, max_chunk, seed)) {
    EXPECT_THAT((*resampler)->Process(absl::MakeConstSpan(x).subspan(position, n), &y), persona::testing::IsOk());
    EXPECT_LE(static_cast<int64_t>(y.size()), Rounded(position + n, in, out)) << "never ahead of the input";
    position += n;
  }
  EXPECT_THAT((*resampler)->Flush(&y), persona::testing::IsOk());
  return y;
}

TEST(ResamplerTest, OutputLengthIsExactlyRoundedAfterFlush) {
  const std::vector<std::pair<int, int>> rates = {{48000, 16000}, {44100, 16000}, {22050, 16000},
                                                  {8000, 16000},  {16000, 48000}, {11025, 16000}};
  for (const auto& [in, out] : rates) {
    for (int64_t n : {0, 1, 2, 3, 5, 100, 999, 4410, 48007}) {
      PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> y, Resample(Tone(in, n, 440.0), in, out));
      EXPECT_EQ(static_cast<int64_t>(y.size()), Rounded(n, in, out)) << in << "->" << out << " n=" << n;
    }
  }
}

TEST(ResamplerTest, StreamingEqualsOneShotForAnyChunking) {
  const std::vector<float> x = Tone(44100, 44100 * 2 + 17, 523.25);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> expected, Resample(x, 44100, 16000));
  for (size_t max_chunk : {size_t{1}, size_t{37}, size_t{4096}, size_t{20000}}) {
    const std::vector<float> y = StreamInChunks(44100, 16000, x, max_chunk, static_cast<uint32_t>(max_chunk));
    ASSERT_EQ(y.size(), expected.size());
    double worst = 0;
    for (size_t i = 0; i < y.size(); ++i) worst = std::max(worst, static_cast<double>(std::abs(y[i] - expected[i])));
    EXPECT_LE(worst, 1e-6) << "max chunk " << max_chunk;
  }
}

TEST(ResamplerTest, PreservesTheToneAndIsTimeAligned) {
  const std::vector<float> x = Tone(48000, 48000, 1000.0);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> y, Resample(x, 48000, 16000));
  ASSERT_EQ(y.size(), 16000u);
  // Away from the edges the output is the same tone sampled at 16 kHz, with
  // no delay: compare against the ideal signal.
  double worst = 0;
  for (size_t i = 1000; i < 15000; ++i) {
    const double ideal = 0.5 * std::sin(2 * M_PI * 1000.0 * i / 16000);
    worst = std::max(worst, std::abs(y[i] - ideal));
  }
  EXPECT_LT(worst, 1e-3);
}

TEST(ResamplerTest, EqualRatesPassThroughUntouched) {
  const std::vector<float> x = Tone(16000, 1234, 300.0);
  PERSONA_ASSERT_OK_AND_ASSIGN(auto resampler, StreamingResampler::Create(16000, 16000));
  std::vector<float> y;
  PERSONA_ASSERT_OK(resampler->Process(x, &y));
  PERSONA_ASSERT_OK(resampler->Flush(&y));
  EXPECT_EQ(y, x);
}

TEST(ResamplerTest, ProcessAfterFlushFailsUntilReset) {
  PERSONA_ASSERT_OK_AND_ASSIGN(auto resampler, StreamingResampler::Create(48000, 16000));
  std::vector<float> y;
  PERSONA_ASSERT_OK(resampler->Process(Tone(48000, 480, 100.0), &y));
  PERSONA_ASSERT_OK(resampler->Flush(&y));
  EXPECT_EQ(y.size(), 160u);
  EXPECT_THAT(resampler->Process(Tone(48000, 480, 100.0), &y), StatusIs(absl::StatusCode::kFailedPrecondition));
  resampler->Reset();
  y.clear();
  PERSONA_ASSERT_OK(resampler->Process(Tone(48000, 4800, 100.0), &y));
  PERSONA_ASSERT_OK(resampler->Flush(&y));
  EXPECT_EQ(y.size(), 1600u);
}

TEST(ResamplerTest, RejectsImplausibleRates) {
  EXPECT_THAT(StreamingResampler::Create(0, 16000), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(StreamingResampler::Create(16000, 1000000), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(Resample(Tone(16000, 10, 1.0), -5, 16000), StatusIs(absl::StatusCode::kInvalidArgument));
}

}  // namespace
}  // namespace persona::audio
