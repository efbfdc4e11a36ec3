// CounterNoise: uniform noise for decoding as a pure function of (seed,
// draw, element), SplitMix64 over integer tensors on the samples' own
// device. A window's seed already follows from its session's seed and its
// index (engine::WindowScheduler), and the draw counter advances once per
// random choice of the decoding (each step's re-masking and token sampling,
// each style layer), so every value is keyed by (seed, window, step): a
// sample's noise does not depend on its batch neighbours, and the same code
// runs on CPU and CUDA. The per-(seed, draw) keys are made on the host up
// front and moved to the device once: the decoding loop copies nothing from
// the host.
//
// Include only from core/model sources. Not thread-safe (one decoding owns
// one).
#ifndef PERSONA_CORE_MODEL_COUNTER_NOISE_H_
#define PERSONA_CORE_MODEL_COUNTER_NOISE_H_

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <vector>

namespace persona::model {

class CounterNoise {
 public:
  // One seed per sample; `max_draws`: how many draws the decoding takes.
  CounterNoise(const std::vector<uint64_t>& seeds, int64_t max_draws, const torch::Device& device);

  // The next draw: (B, shape...) float32 uniform in (0, 1), multiples of
  // 2^-23 offset by half a step (never 0 or 1).
  torch::Tensor NextUniform(at::IntArrayRef shape);
  // The same with the sample dimension second: (leading, B, shape...), each
  // sample's values still its own (for per-part draws of (P, B, ...)).
  torch::Tensor NextUniformParts(int64_t leading, at::IntArrayRef shape);

  // The next draw is `draw` (a decoding's phases start at fixed draws).
  void Seek(int64_t draw) { draw_ = draw; }

  int64_t samples() const { return keys_.size(1); }
  int64_t draws() const { return draw_; }

 private:
  torch::Tensor keys_;  // (max_draws, B) int64 on the device
  std::map<int64_t, torch::Tensor> counters_;  // Element count -> (count) Weyl offsets.
  int64_t draw_ = 0;
};

// SplitMix64's finaliser: over int64 tensors (two's-complement wrap-around)
// and over one value on the host.
torch::Tensor SplitMix64(torch::Tensor z);
uint64_t SplitMix64(uint64_t z);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_COUNTER_NOISE_H_
