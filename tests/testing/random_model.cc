#include "tests/testing/random_model.h"

#include "core/model/checkpoint.h"

namespace persona::testing {

absl::Status WriteRandomModelDirectory(const model::ModelConfig& config, uint64_t seed, const std::string& dir) {
  torch::manual_seed(seed);
  model::nn::PersonaNet net(config);
  {
    torch::NoGradGuard no_grad;
    net->speaker_betas.fill_(0.1);
  }
  return model::SaveModelDirectory(net, dir, "# Random weights for tests\n");
}

model::ModelConfig SmallTestConfig() {
  model::ModelConfig config = model::SmallConfig();
  config.name = "persona-small-random";
  config.speakers = {{"2", "scott", false}};
  config.default_speaker_id = "2";
  return config;
}

}  // namespace persona::testing
