#include "core/engine/window_cost.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/audio/features.h"
#include "tests/testing/fake_gesture_model.h"
#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::FakeGestureModel;
using ::persona::testing::StatusIs;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

WindowCostModel Costs(std::vector<WindowCostModel::Curve> curves, int max_batch_size) {
  auto costs = WindowCostModel::FromCurves(std::move(curves), max_batch_size);
  EXPECT_TRUE(costs.ok()) << costs.status();
  return *std::move(costs);
}

TEST(WindowCostModelTest, CallsCostWhatTheirCurveSaysBetweenAndBeyondItsPoints) {
  // 1 step: 20 ms alone, 30 ms for 2, 70 ms for 8 windows.
  const WindowCostModel costs =
      Costs({{18, {{1, 0.5}}}, {1, {{1, 0.020}, {2, 0.030}, {8, 0.070}}}}, /*max_batch_size=*/16);
  EXPECT_NEAR(costs.CallSeconds(1, 1), 0.020, 1e-12);
  EXPECT_NEAR(costs.CallSeconds(1, 5), 0.050, 1e-12) << "between 2 and 8";
  EXPECT_NEAR(costs.CallSeconds(1, 16), 2 * 0.070, 1e-12) << "past the last point: its cost per window";
  EXPECT_NEAR(costs.CallSeconds(18, 3), 1.5, 1e-12) << "one point: no batching gain";
  EXPECT_NEAR(costs.CallSeconds(4, 1), 0.5, 1e-12) << "an unmeasured step count takes the next above";
  EXPECT_NEAR(costs.CallSeconds(30, 1), 0.5, 1e-12) << "or the largest";
}

TEST(WindowCostModelTest, AStreamIsPricedAtItsWindowsCostInFullBatches) {
  const model::ModelConfig config;
  const StreamProfile live = LiveProfile(config);        // Hop 4 frames: 7.5 windows a second.
  const StreamProfile quality = QualityProfile(config);  // Hop 96: 0.3125.
  ASSERT_EQ(live.plan.hop_frames, 4);
  ASSERT_EQ(quality.plan.hop_frames, 96);
  const WindowCostModel costs = Costs(
      {{live.decoding.steps, {{1, 0.020}, {16, 0.128}}}, {quality.decoding.steps, {{1, 0.05}, {16, 0.64}}}}, 16);
  EXPECT_NEAR(costs.StreamShare(live), 7.5 * 0.128 / 16, 1e-12) << "6 %, where a window alone costs 15 %";
  EXPECT_NEAR(costs.StreamShare(quality), 30.0 / 96 * 0.64 / 16, 1e-12);
}

TEST(WindowCostModelTest, BadCurvesAreRefused) {
  EXPECT_THAT(WindowCostModel::FromCurves({}, 16), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(WindowCostModel::FromCurves({{1, {}}}, 16),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("empty")));
  EXPECT_THAT(WindowCostModel::FromCurves({{1, {{2, 0.1}, {2, 0.2}}}}, 16),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("point 1")));
  EXPECT_THAT(WindowCostModel::FromCurves({{1, {{1, -0.1}}}}, 16), StatusIs(absl::StatusCode::kInvalidArgument));
}

TEST(WindowCostModelTest, MeasuresEachProfileInDoublingBatchesOfSteadyStateWindows) {
  FakeGestureModel model;
  const std::vector<StreamProfile> profiles = BuiltInProfiles(model.config());
  auto costs = WindowCostModel::Measure(model, profiles, /*max_batch_size=*/12);
  ASSERT_TRUE(costs.ok()) << costs.status();
  ASSERT_EQ(costs->curves().size(), 3u);
  for (const WindowCostModel::Curve& curve : costs->curves()) {
    std::vector<int> windows;
    for (const auto& [n, seconds] : curve.points) windows.push_back(n);
    EXPECT_THAT(windows, ElementsAre(1, 2, 4, 8, 12)) << curve.steps << " steps: up to max_batch_size";
  }
  // A warm-up call, then each batch twice, per profile.
  auto log = model.log();
  absl::MutexLock lock(&log->mu);
  const auto& calls = log->calls;
  ASSERT_EQ(calls.size(), 1u + 3 * 2 * 5);
  for (size_t i = 1; i < calls.size(); ++i) {
    const StreamProfile& profile = profiles[(i - 1) / 10];
    for (const model::WindowRequest& request : calls[i].requests) {
      EXPECT_EQ(request.decoding.steps, profile.decoding.steps);
      EXPECT_EQ(static_cast<int>(request.locked_tokens[0].size()), profile.plan.locked_prefix_tokens())
          << "a running stream's window, its prefix locked";
      EXPECT_EQ(static_cast<int>(request.audio_features.size()),
                profile.plan.window_frames * audio::kFrameFeatureDims);
    }
  }
}

TEST(WindowCostModelTest, ASlowModelIsMeasuredWithinTheBudget) {
  FakeGestureModel::Options slow;
  slow.latency_per_call = absl::Milliseconds(50);
  FakeGestureModel model(slow);
  auto costs = WindowCostModel::Measure(model, BuiltInProfiles(model.config()), 16, absl::Milliseconds(100));
  ASSERT_TRUE(costs.ok()) << costs.status();
  for (const WindowCostModel::Curve& curve : costs->curves()) {
    ASSERT_EQ(curve.points.size(), 1u) << "a second batch size would pass the budget";
    EXPECT_EQ(curve.points[0].first, 1);
    EXPECT_GE(curve.points[0].second, 0.05);
  }
  // Priced without a batching gain it never measured: 16 windows cost 16 alone.
  EXPECT_NEAR(costs->CallSeconds(1, 16), 16 * costs->CallSeconds(1, 1), 1e-12);
}

TEST(WindowCostModelTest, AModelThatFailsSaysSoNamingTheProfile) {
  FakeGestureModel::Options refusing;
  refusing.refused_speaker_index = 0;
  FakeGestureModel model(refusing);
  EXPECT_THAT(WindowCostModel::Measure(model, BuiltInProfiles(model.config()), 16),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("measuring window costs, profile quality")));
}

}  // namespace
}  // namespace persona::engine
