// Model directories with random weights, for tests that need a real
// (libtorch) model without training one. Deterministic in the seed.
#ifndef PERSONA_TESTS_TESTING_RANDOM_MODEL_H_
#define PERSONA_TESTS_TESTING_RANDOM_MODEL_H_

#include <string>

#include "absl/status/status.h"
#include "core/model/model_config.h"

namespace persona::testing {

// Writes config.json + model.safetensors of a randomly initialised model.
absl::Status WriteRandomModelDirectory(const model::ModelConfig& config, uint64_t seed, const std::string& dir);

// The small preset with one speaker "2" (scott) and betas of 0.1.
model::ModelConfig SmallTestConfig();

}  // namespace persona::testing

#endif  // PERSONA_TESTS_TESTING_RANDOM_MODEL_H_
