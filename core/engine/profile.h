// StreamProfile: a named pair of window plan and decoding settings.
//   quality      the paper's sliding window (W 128, S 96, 8 locked tokens,
//                18 decoding steps); frames arrive in 3.2 s bursts.
//   low_latency  for live meetings: hop 16 frames (4 new tokens), 28 locked
//                tokens, 4 decoding steps, a 4-frame crossfade; a frame is
//                final about 0.67 s after its audio plus compute.
// Value type; thread-safe.
#ifndef PERSONA_CORE_ENGINE_PROFILE_H_
#define PERSONA_CORE_ENGINE_PROFILE_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/window_plan.h"
#include "core/model/gesture_model.h"
#include "core/model/model_config.h"

namespace persona::engine {

struct StreamProfile {
  std::string name;
  WindowPlan plan;
  model::DecodingOptions decoding;
};

StreamProfile QualityProfile(const model::ModelConfig& config);
StreamProfile LowLatencyProfile(const model::ModelConfig& config);
// Both, quality first.
std::vector<StreamProfile> BuiltInProfiles(const model::ModelConfig& config);
absl::StatusOr<StreamProfile> ProfileByName(const model::ModelConfig& config, const std::string& name);

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_PROFILE_H_
