#include "core/engine/window_plan.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/engine/overlap_add.h"

namespace persona::engine {
namespace {

TEST(WindowPlanTest, QualityPlanIsThePapersWindowing) {
  const WindowPlan plan = QualityPlan();
  EXPECT_TRUE(plan.Validate().ok());
  EXPECT_EQ(plan.locked_prefix_tokens(), 8);
  EXPECT_EQ(plan.WindowStart(3), 288);
  EXPECT_EQ(plan.WindowEnd(3), 416);
  // K = ceil((T - W) / S) + 1 for T >= W.
  for (int64_t total : {128, 129, 224, 225, 1000, 1923, 1906}) {
    const int64_t expected = static_cast<int64_t>(std::ceil((total - 128) / 96.0)) + 1;
    EXPECT_EQ(plan.WindowCount(total), expected) << total;
  }
  EXPECT_EQ(plan.WindowCount(1), 1);
  EXPECT_EQ(plan.WindowCount(127), 1);
  // Window k contributes over its whole span; frames before the next
  // window's start are final.
  EXPECT_EQ(plan.ContributionBegin(2), 192);
  EXPECT_EQ(plan.FinalAfterWindow(0), 96);
  EXPECT_NEAR(plan.AlgorithmicLatencySeconds(), 128 / 30.0, 1e-9);
}

TEST(WindowPlanTest, LowLatencyPlanPutsNewFramesAtTheWindowEnd) {
  const WindowPlan plan = LowLatencyPlan();
  EXPECT_TRUE(plan.Validate().ok());
  EXPECT_EQ(plan.locked_prefix_tokens(), 28);
  EXPECT_EQ(plan.WindowStart(0), -112);
  EXPECT_EQ(plan.WindowEnd(0), 16) << "the first frames are final after 16 frames of audio";
  // A 12-frame crossfade: the last 12 frames of each window wait for the
  // next one, whose decoder sees them with context on both sides.
  EXPECT_EQ(plan.crossfade_frames, 12);
  EXPECT_EQ(plan.ContributionBegin(1), 4);
  EXPECT_EQ(plan.FinalAfterWindow(0), 4);
  EXPECT_EQ(plan.WindowCount(16), 1);
  EXPECT_EQ(plan.WindowCount(17), 2);
  EXPECT_NEAR(plan.AlgorithmicLatencySeconds(), 28 / 30.0, 1e-9);
}

TEST(WindowPlanTest, RejectsInconsistentPlans) {
  WindowPlan plan = QualityPlan();
  plan.crossfade_frames = 40;  // > W - S
  EXPECT_FALSE(plan.Validate().ok());
  plan = QualityPlan();
  plan.hop_frames = 90;  // not whole tokens
  EXPECT_FALSE(plan.Validate().ok());
}

TEST(ShiftedHannTest, IsStrictlyPositiveAndSymmetric) {
  for (int n = 0; n < 128; ++n) {
    EXPECT_GT(ShiftedHann(n, 128), 0.0);
    EXPECT_NEAR(ShiftedHann(n, 128), ShiftedHann(127 - n, 128), 1e-12);
  }
  EXPECT_NEAR(ShiftedHann(0, 128), 0.5 * (1 - std::cos(2 * M_PI / 129)), 1e-15);
}

// Overlap-add of windows that all hold the same constant gives that
// constant: the normalised envelope weights sum to one at every frame.
TEST(OverlapAddTest, NormalisedWeightsSumToOne) {
  for (const WindowPlan& plan : {QualityPlan(), LowLatencyPlan()}) {
    OverlapAdd ola(plan, 2);
    std::vector<float> ones(plan.window_frames * 2, 1.0f);
    std::vector<float> out;
    for (int64_t k = 0; k < 12; ++k) {
      ola.AddWindow(k, ones);
      ola.PopFinal(1 << 30, false, &out);
      EXPECT_LE(ola.retained_frames(), static_cast<size_t>(plan.window_frames)) << "bounded";
    }
    ola.PopFinal(plan.WindowEnd(11), true, &out);
    ASSERT_EQ(out.size(), static_cast<size_t>(plan.WindowEnd(11)) * 2);
    for (float v : out) ASSERT_NEAR(v, 1.0f, 1e-6);
  }
}

TEST(OverlapAddTest, BlendsTheOverlapWithThePapersHannWeights) {
  const WindowPlan plan = QualityPlan();
  OverlapAdd ola(plan, 1);
  ola.AddWindow(0, std::vector<float>(128, 0.0f));
  ola.AddWindow(1, std::vector<float>(128, 1.0f));
  std::vector<float> out;
  ola.PopFinal(224, true, &out);
  ASSERT_EQ(out.size(), 224u);
  EXPECT_FLOAT_EQ(out[95], 0.0f) << "only window 0 covers frame 95";
  for (int t = 96; t < 128; ++t) {
    const double h0 = ShiftedHann(t, 128), h1 = ShiftedHann(t - 96, 128);
    EXPECT_NEAR(out[t], h1 / (h0 + h1), 1e-6) << t;
  }
  EXPECT_FLOAT_EQ(out[128], 1.0f);
}

}  // namespace
}  // namespace persona::engine
