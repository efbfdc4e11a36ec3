#include "core/engine/profile.h"

#include "absl/strings/str_cat.h"

namespace persona::engine {
namespace {

WindowPlan Sized(WindowPlan plan, const model::ModelConfig& config) {
  plan.window_frames = config.window_frames;
  plan.downsample = config.downsample_factor();
  return plan;
}

}  // namespace

StreamProfile QualityProfile(const model::ModelConfig& config) {
  return StreamProfile{"quality", Sized(QualityPlan(), config), config.generation};
}

StreamProfile LowLatencyProfile(const model::ModelConfig& config) {
  StreamProfile profile{"low_latency", Sized(LowLatencyPlan(), config), config.generation};
  // Only hop / downsample = 4 tokens are new per window: 4 steps follow the
  // cosine schedule 4, 3, 2, 1 exactly.
  profile.decoding.steps = profile.plan.hop_frames / profile.plan.downsample;
  return profile;
}

std::vector<StreamProfile> BuiltInProfiles(const model::ModelConfig& config) {
  return {QualityProfile(config), LowLatencyProfile(config)};
}

absl::StatusOr<StreamProfile> ProfileByName(const model::ModelConfig& config, const std::string& name) {
  for (StreamProfile& profile : BuiltInProfiles(config)) {
    if (profile.name == name) return profile;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown profile '", name, "' (quality or low_latency)"));
}

}  // namespace persona::engine
