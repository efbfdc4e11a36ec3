// StreamProfile: a window plan and decoding settings, one per ProfileKind.
//   quality      the paper's sliding window (W 128, S 96, 8 locked tokens,
//                18 decoding steps); frames arrive in 3.2 s bursts.
//   low_latency  for live meetings: hop 16 frames (4 new tokens), 28 locked
//                tokens, 4 decoding steps, a 12-frame crossfade; a frame is
//                final about 0.93 s after its audio plus compute.
//   live         for meetings that need the avatar to move with the voice:
//                hop 4 frames (one new token), 30 locked tokens (the last
//                overlapping one is decoded again), one decoding step, no
//                crossfade (a handover offset instead), the body 16 frames
//                behind the face; a frame waits at most 0.13 s for its
//                audio plus compute.
// Value type; thread-safe.
#ifndef PERSONA_CORE_ENGINE_PROFILE_H_
#define PERSONA_CORE_ENGINE_PROFILE_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/engine/window_plan.h"
#include "core/model/gesture_model.h"
#include "core/model/model_config.h"

namespace persona::engine {

// The built-in profiles; the RPC's Profile enum maps onto these one to one.
enum class ProfileKind { kQuality, kLowLatency, kLive };
inline constexpr int kNumProfileKinds = 3;

// "quality", "low_latency" or "live": the name in flags, logs and metric
// labels.
absl::string_view ProfileName(ProfileKind kind);
// The kind `name` names; INVALID_ARGUMENT listing the names otherwise.
absl::StatusOr<ProfileKind> ParseProfileKind(absl::string_view name);

struct StreamProfile {
  ProfileKind kind = ProfileKind::kQuality;
  WindowPlan plan;
  model::DecodingOptions decoding;

  absl::string_view name() const { return ProfileName(kind); }
};

StreamProfile QualityProfile(const model::ModelConfig& config);
StreamProfile LowLatencyProfile(const model::ModelConfig& config);
StreamProfile LiveProfile(const model::ModelConfig& config);
StreamProfile BuiltInProfile(const model::ModelConfig& config, ProfileKind kind);
// All three, in ProfileKind order.
std::vector<StreamProfile> BuiltInProfiles(const model::ModelConfig& config);

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_PROFILE_H_
