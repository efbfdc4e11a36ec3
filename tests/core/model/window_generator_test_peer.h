// Test access to WindowGenerator's decoding steps (WindowGenerator befriends
// this class), so the production header offers no test-only hook.
// Thread-safety as WindowGenerator::Generate.
#ifndef PERSONA_TESTS_CORE_MODEL_WINDOW_GENERATOR_TEST_PEER_H_
#define PERSONA_TESTS_CORE_MODEL_WINDOW_GENERATOR_TEST_PEER_H_

#include <functional>

#include "core/model/generation.h"

namespace persona::model {

class WindowGeneratorTestPeer {
 public:
  // Called before each CMT forward: part, step, the ids fed in (masked
  // positions hold the mask id) and the mask chosen for this step (B, T').
  using StepObserver = std::function<void(int part, int step, const torch::Tensor& ids, const torch::Tensor& is_mask)>;

  // One-off generation with `net`'s current weights, watching every step.
  static GenerationResult Generate(nn::PersonaNet& net, const GenerationBatch& batch,
                                   const StepObserver& observer = nullptr) {
    return WindowGenerator(net).Generate(batch, observer);
  }
};

}  // namespace persona::model

#endif  // PERSONA_TESTS_CORE_MODEL_WINDOW_GENERATOR_TEST_PEER_H_
