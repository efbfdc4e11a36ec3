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
  for (ProfileKind kind : {ProfileKind::kQuality, ProfileKind::kLowLatency}) {
    absl::StatusOr<ProfileKind> parsed = ParseProfileKind(ProfileName(kind));
    ASSERT_THAT(parsed, IsOk());
    EXPECT_EQ(*parsed, kind);
  }
  EXPECT_EQ(ProfileName(ProfileKind::kLowLatency), "low_latency");
  EXPECT_THAT(ParseProfileKind("Quality"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("quality or low_latency")));
}

TEST(ProfileTest, EachBuiltInProfileCarriesItsKindAndPlan) {
  const model::ModelConfig config = model::SmallConfig();
  const StreamProfile quality = BuiltInProfile(config, ProfileKind::kQuality);
  const StreamProfile live = BuiltInProfile(config, ProfileKind::kLowLatency);
  EXPECT_EQ(quality.kind, ProfileKind::kQuality);
  EXPECT_EQ(quality.name(), "quality");
  EXPECT_EQ(quality.plan.hop_frames, 96);
  EXPECT_EQ(live.kind, ProfileKind::kLowLatency);
  EXPECT_EQ(live.name(), "low_latency");
  EXPECT_EQ(live.plan.hop_frames, 16);
  EXPECT_EQ(live.plan.crossfade_frames, 12);
  EXPECT_EQ(live.decoding.steps, 4);
  const std::vector<StreamProfile> both = BuiltInProfiles(config);
  ASSERT_EQ(both.size(), 2u);
  EXPECT_EQ(both[0].kind, ProfileKind::kQuality);
  EXPECT_EQ(both[1].kind, ProfileKind::kLowLatency);
}

}  // namespace
}  // namespace persona::engine
