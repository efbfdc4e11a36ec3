#include "core/engine/profile.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/model/model_config.h"
#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

TEST(ProfileTest, NamesAndKindsMapOneToOne) {
  for (ProfileKind kind : {ProfileKind::kQuality, ProfileKind::kLowLatency, ProfileKind::kLive}) {
    absl::StatusOr<ProfileKind> parsed = ParseProfileKind(ProfileName(kind));
    ASSERT_THAT(parsed, IsOk());
    EXPECT_EQ(*parsed, kind);
  }
  EXPECT_EQ(ProfileName(ProfileKind::kLowLatency), "low_latency");
  EXPECT_EQ(ProfileName(ProfileKind::kLive), "live");
  EXPECT_THAT(ParseProfileKind("Quality"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("quality, low_latency or live")));
}

TEST(ProfileTest, EachBuiltInProfileCarriesItsKindAndPlan) {
  const model::ModelConfig config = model::SmallConfig();
  const StreamProfile quality = BuiltInProfile(config, ProfileKind::kQuality);
  const StreamProfile low_latency = BuiltInProfile(config, ProfileKind::kLowLatency);
  const StreamProfile live = BuiltInProfile(config, ProfileKind::kLive);
  EXPECT_EQ(quality.kind, ProfileKind::kQuality);
  EXPECT_EQ(quality.name(), "quality");
  EXPECT_EQ(quality.plan.hop_frames, 96);
  EXPECT_EQ(low_latency.kind, ProfileKind::kLowLatency);
  EXPECT_EQ(low_latency.name(), "low_latency");
  EXPECT_EQ(low_latency.plan.hop_frames, 16);
  EXPECT_EQ(low_latency.plan.crossfade_frames, 12);
  EXPECT_EQ(low_latency.decoding.steps, 4);
  EXPECT_EQ(live.kind, ProfileKind::kLive);
  EXPECT_EQ(live.plan.hop_frames, 4) << "one new token a window";
  EXPECT_EQ(live.plan.crossfade_frames, 0);
  EXPECT_GT(live.plan.handover_decay_frames, 0);
  EXPECT_EQ(live.plan.locked_prefix_tokens(), config.tokens_per_window() - 2)
      << "one new token, and the one before it decoded again";
  EXPECT_EQ(live.decoding.steps, 1) << "both in one pass";
  const std::vector<StreamProfile> all = BuiltInProfiles(config);
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].kind, ProfileKind::kQuality);
  EXPECT_EQ(all[1].kind, ProfileKind::kLowLatency);
  EXPECT_EQ(all[2].kind, ProfileKind::kLive);
}

// Models with other window sizes keep one new token a window.
TEST(ProfileTest, TheLiveProfileFitsAnyWindowSize) {
  model::ModelConfig config = model::SmallConfig();
  config.window_frames = 64;
  const StreamProfile live = LiveProfile(config);
  EXPECT_THAT(live.plan.Validate(), IsOk());
  EXPECT_EQ(live.plan.hop_frames, config.downsample_factor());
  EXPECT_EQ(live.plan.WindowEnd(0), config.downsample_factor());
}

}  // namespace
}  // namespace persona::engine
