#include "core/engine/profile.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace persona::engine {
namespace {

// The built-in plans are for 128-frame windows; other window sizes keep
// their proportions (quality: hop 3/4, overlap 1/4; low latency: hop 1/8,
// crossfade 1/32, pre-roll = W - hop). Engine::Create validates the result.
WindowPlan Sized(const WindowPlan& base, const model::ModelConfig& config) {
  WindowPlan plan = base;
  const int w = config.window_frames;
  plan.window_frames = w;
  plan.hop_frames = base.hop_frames * w / base.window_frames;
  plan.crossfade_frames = base.crossfade_frames * w / base.window_frames;
  plan.preroll_frames = base.preroll_frames * w / base.window_frames;
  plan.downsample = config.downsample_factor();
  return plan;
}

}  // namespace

absl::string_view ProfileName(ProfileKind kind) {
  switch (kind) {
    case ProfileKind::kQuality:
      return "quality";
    case ProfileKind::kLowLatency:
      return "low_latency";
    case ProfileKind::kLive:
      return "live";
  }
  return "unknown";
}

absl::StatusOr<ProfileKind> ParseProfileKind(absl::string_view name) {
  for (ProfileKind kind : {ProfileKind::kQuality, ProfileKind::kLowLatency, ProfileKind::kLive}) {
    if (name == ProfileName(kind)) return kind;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown profile '", name, "' (quality, low_latency or live)"));
}

StreamProfile QualityProfile(const model::ModelConfig& config) {
  return StreamProfile{ProfileKind::kQuality, Sized(QualityPlan(), config), config.generation};
}

StreamProfile LowLatencyProfile(const model::ModelConfig& config) {
  StreamProfile profile{ProfileKind::kLowLatency, Sized(LowLatencyPlan(), config), config.generation};
  // Only hop / downsample = 4 tokens are new per window: 4 steps follow the
  // cosine schedule 4, 3, 2, 1 exactly.
  profile.decoding.steps = profile.plan.hop_frames / profile.plan.downsample;
  return profile;
}

StreamProfile LiveProfile(const model::ModelConfig& config) {
  // One token a hop at any window size; every other token is locked.
  WindowPlan plan = LivePlan();
  plan.window_frames = config.window_frames;
  plan.downsample = config.downsample_factor();
  plan.hop_frames = plan.downsample;
  plan.preroll_frames = plan.window_frames - plan.hop_frames;
  plan.body_delay_frames = std::min(plan.body_delay_frames, plan.window_frames - plan.hop_frames - 2);
  plan.redecoded_tokens = std::min(plan.redecoded_tokens, (plan.window_frames - plan.hop_frames) / plan.downsample);
  StreamProfile profile{ProfileKind::kLive, plan, config.generation};
  // The new token and the one decoded again in one step: a step each cost
  // 20-28 % more per window (a second CMT pass) for motion the evaluation
  // could not tell apart (FGD 3344 against 3698 within the runs' spread,
  // the same jitter and joins; docs/performance.md, "The live profile").
  profile.decoding.steps = 1;
  return profile;
}

std::vector<StreamProfile> BuiltInProfiles(const model::ModelConfig& config) {
  return {QualityProfile(config), LowLatencyProfile(config), LiveProfile(config)};
}

StreamProfile BuiltInProfile(const model::ModelConfig& config, ProfileKind kind) {
  switch (kind) {
    case ProfileKind::kLowLatency:
      return LowLatencyProfile(config);
    case ProfileKind::kLive:
      return LiveProfile(config);
    case ProfileKind::kQuality:
      break;
  }
  return QualityProfile(config);
}

}  // namespace persona::engine
