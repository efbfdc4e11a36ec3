// Tests for CounterNoise: the decoding's on-device, counter-based noise.
#include "core/model/counter_noise.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdint>

namespace persona::model {
namespace {

TEST(CounterNoiseTest, SplitMix64MatchesTheReferenceSequence) {
  // SplitMix64 seeded with 0: the state advances by the golden gamma and
  // its first outputs are these (Vigna's splitmix64.c), on tensors and on
  // the host alike.
  constexpr uint64_t kGamma = 0x9E3779B97F4A7C15ULL;
  const uint64_t expected[] = {0xE220A8397B1DCDAFULL, 0x6E789E6AA1B965F4ULL, 0x06C45D188009454FULL};
  for (int i = 0; i < 3; ++i) {
    const uint64_t state = kGamma * static_cast<uint64_t>(i + 1);
    EXPECT_EQ(SplitMix64(state), expected[i]) << "output " << i;
    const auto tensor = torch::full({1}, static_cast<int64_t>(state), torch::kLong);
    EXPECT_EQ(static_cast<uint64_t>(SplitMix64(tensor).item<int64_t>()), expected[i]) << "output " << i;
  }
}

TEST(CounterNoiseTest, EveryValueIsTheDocumentedFunctionOfSeedDrawAndElement) {
  // Computed on the host, one value at a time: key = SplitMix64(seed ^
  // SplitMix64((draw + 1) gamma)), value i = (top 23 bits of SplitMix64(key +
  // (i + 1) gamma) + 1/2) / 2^23. 100 elements take the vectorised loops.
  constexpr uint64_t kGamma = 0x9E3779B97F4A7C15ULL;
  const std::vector<uint64_t> seeds = {3, 1ULL << 63, 12345678901234567ULL};
  CounterNoise noise(seeds, 2, torch::kCPU);
  for (uint64_t draw = 0; draw < 2; ++draw) {
    auto values = noise.NextUniform({100});
    for (size_t b = 0; b < seeds.size(); ++b) {
      const uint64_t key = SplitMix64(seeds[b] ^ SplitMix64((draw + 1) * kGamma));
      for (uint64_t i = 0; i < 100; ++i) {
        const uint64_t bits = SplitMix64(key + (i + 1) * kGamma);
        const float expected = (static_cast<float>(bits >> 41) + 0.5f) / static_cast<float>(1 << 23);
        ASSERT_EQ(values[b][i].item<float>(), expected) << "draw " << draw << ", sample " << b << ", element " << i;
      }
    }
  }
}

TEST(CounterNoiseTest, ASamplesNoiseDependsOnItsSeedAloneNotOnItsBatch) {
  CounterNoise batched({7, 11, 13}, 3, torch::kCPU);
  CounterNoise alone({11}, 3, torch::kCPU);
  for (int draw = 0; draw < 3; ++draw) {
    auto together = batched.NextUniform({4, 5});
    auto by_itself = alone.NextUniform({4, 5});
    ASSERT_EQ(together.sizes(), (std::vector<int64_t>{3, 4, 5}));
    EXPECT_TRUE(together[1].equal(by_itself[0])) << "draw " << draw;
    EXPECT_FALSE(together[0].equal(together[1])) << "two seeds drew the same values";
  }
  CounterNoise parts({11, 7}, 1, torch::kCPU);
  auto per_part = parts.NextUniformParts(4, {6});  // (P, B, 6)
  CounterNoise same({7}, 1, torch::kCPU);
  EXPECT_TRUE(per_part.select(1, 1).equal(same.NextUniform({4, 6})[0]));
}

TEST(CounterNoiseTest, DrawsDifferAndTheSameSeedRepeatsThem) {
  CounterNoise first({5}, 3, torch::kCPU), second({5}, 3, torch::kCPU);
  auto a = first.NextUniform({64});
  auto b = first.NextUniform({64});
  EXPECT_FALSE(a.equal(b)) << "consecutive draws repeated";
  EXPECT_TRUE(second.NextUniform({64}).equal(a));
  EXPECT_TRUE(second.NextUniform({64}).equal(b));
  EXPECT_EQ(first.draws(), 2);
  first.NextUniform({1});
  EXPECT_THROW(first.NextUniform({1}), c10::Error) << "a draw past the keys it made";
}

TEST(CounterNoiseTest, ValuesAreUniformOnTheOpenUnitInterval) {
  CounterNoise noise({0, 1, UINT64_MAX, 1ULL << 63}, 1, torch::kCPU);
  auto u = noise.NextUniform({50000});
  EXPECT_GT(u.min().item<float>(), 0.0f);
  EXPECT_LT(u.max().item<float>(), 1.0f);
  // Mean 1/2 and variance 1/12 within 5 standard errors of 200 000 values;
  // every tenth of the interval holds a tenth of them.
  EXPECT_NEAR(u.mean().item<double>(), 0.5, 5 * std::sqrt(1.0 / 12 / 200000));
  EXPECT_NEAR(u.var().item<double>(), 1.0 / 12, 0.002);
  auto bins = torch::histc(u, 10, 0, 1);
  for (int bin = 0; bin < 10; ++bin) EXPECT_NEAR(bins[bin].item<double>() / 200000, 0.1, 0.004) << "bin " << bin;
  // Neighbouring elements are not correlated (a weak counter mix would be).
  auto flat = u.flatten();
  auto x = flat.narrow(0, 0, flat.size(0) - 1) - 0.5, y = flat.narrow(0, 1, flat.size(0) - 1) - 0.5;
  EXPECT_NEAR((x * y).mean().item<double>() / (1.0 / 12), 0.0, 0.015);
}

}  // namespace
}  // namespace persona::model
