#include "core/model/counter_noise.h"

namespace persona::model {
namespace {

// SplitMix64's constants (Vigna's splitmix64.c), as int64 for tensors.
constexpr uint64_t kGolden = 0x9E3779B97F4A7C15ULL;
constexpr uint64_t kMix1 = 0xBF58476D1CE4E5B9ULL;
constexpr uint64_t kMix2 = 0x94D049BB133111EBULL;

int64_t AsInt64(uint64_t bits) { return static_cast<int64_t>(bits); }  // Two's complement.

// Logical right shift of int64 values: libtorch shifts signed values
// arithmetically, so the sign bits shifted in are masked off.
torch::Tensor ShiftRightLogical(const torch::Tensor& x, int64_t bits) {
  return x.bitwise_right_shift(bits).bitwise_and((int64_t{1} << (64 - bits)) - 1);
}

}  // namespace

torch::Tensor SplitMix64(torch::Tensor z) {
  z = z.bitwise_xor(ShiftRightLogical(z, 30)).mul(AsInt64(kMix1));
  z = z.bitwise_xor(ShiftRightLogical(z, 27)).mul(AsInt64(kMix2));
  return z.bitwise_xor(ShiftRightLogical(z, 31));
}

uint64_t SplitMix64(uint64_t z) {
  z = (z ^ (z >> 30)) * kMix1;
  z = (z ^ (z >> 27)) * kMix2;
  return z ^ (z >> 31);
}

CounterNoise::CounterNoise(const std::vector<uint64_t>& seeds, int64_t max_draws, const torch::Device& device) {
  TORCH_CHECK(!seeds.empty() && max_draws > 0, "CounterNoise: needs samples and draws");
  auto keys = torch::empty({max_draws, static_cast<int64_t>(seeds.size())}, torch::kLong);
  auto* out = keys.data_ptr<int64_t>();
  for (int64_t draw = 0; draw < max_draws; ++draw) {
    // Distinct (seed, draw) pairs give unrelated keys, so their streams
    // (key + i x golden) do not overlap.
    const uint64_t salt = SplitMix64(static_cast<uint64_t>(draw + 1) * kGolden);
    for (size_t b = 0; b < seeds.size(); ++b) *out++ = AsInt64(SplitMix64(seeds[b] ^ salt));
  }
  keys_ = keys.to(device);
}

torch::Tensor CounterNoise::NextUniform(at::IntArrayRef shape) {
  TORCH_CHECK(draw_ < keys_.size(0), "CounterNoise: more than the ", keys_.size(0), " draws it was made for");
  int64_t elements = 1;
  for (int64_t size : shape) elements *= size;
  auto& counter = counters_[elements];
  if (!counter.defined()) counter = torch::arange(1, elements + 1, keys_.options()).mul(AsInt64(kGolden));
  auto bits = SplitMix64(keys_[draw_++].unsqueeze(1).add(counter.unsqueeze(0)));
  // The top 23 bits: (k + 1/2) / 2^23 is exact in float32 and inside (0, 1).
  auto uniform = ShiftRightLogical(bits, 41).to(torch::kFloat32).add(0.5).mul(1.0 / (1 << 23));
  std::vector<int64_t> full = {samples()};
  full.insert(full.end(), shape.begin(), shape.end());
  return uniform.view(full);
}

torch::Tensor CounterNoise::NextUniformParts(int64_t leading, at::IntArrayRef shape) {
  std::vector<int64_t> full = {leading};
  full.insert(full.end(), shape.begin(), shape.end());
  return NextUniform(full).transpose(0, 1);
}

}  // namespace persona::model
