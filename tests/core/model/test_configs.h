// Small model configs for fast tests (a forward pass in milliseconds).
#ifndef PERSONA_TESTS_CORE_MODEL_TEST_CONFIGS_H_
#define PERSONA_TESTS_CORE_MODEL_TEST_CONFIGS_H_

#include <cstdlib>
#include <string>

#include "core/model/model_config.h"
#include "core/model/torch_gesture_model.h"

namespace persona::model::testing {

// The device the model tests run their models on: PERSONA_TEST_DEVICE
// (cpu, cuda:N; scripts/gpu_check.sh sets it), cpu when unset.
inline std::string TestDevice() {
  const char* device = std::getenv("PERSONA_TEST_DEVICE");
  return device != nullptr && *device != '\0' ? device : "cpu";
}

inline ModelLoadOptions TestLoadOptions(const std::string& precision = "fp32") {
  ModelLoadOptions options;
  options.device = TestDevice();
  options.precision = precision;
  return options;
}

// Every component present, every size tiny; two speakers.
inline ModelConfig TinyConfig() {
  ModelConfig config = SmallConfig();
  config.name = "persona-tiny-test";
  config.rvq.width = 16;
  config.rvq.code_dim = 16;
  config.rvq.num_codes = 40;  // SMoC: 5 regions of 8.
  config.rvq.msaf_heads = 2;
  config.rvq.cpa_heads = 2;
  config.rvq.phoneme_hidden = 8;
  config.cmt = TransformerConfig{32, 1, 2, 48, 0.1f};
  config.srt = TransformerConfig{32, 1, 2, 48, 0.1f};
  config.speech.hidden = 16;
  config.generation.steps = 6;
  config.speakers = {{"2", "scott", false}, {"4", "lawrence", false}};
  config.default_speaker_id = "2";
  return config;
}

}  // namespace persona::model::testing

#endif  // PERSONA_TESTS_CORE_MODEL_TEST_CONFIGS_H_
