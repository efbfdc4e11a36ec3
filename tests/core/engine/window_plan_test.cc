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

TEST(WindowPlanTest, LivePlanMakesEachWindowsNewTokenFinalAtOnce) {
  const WindowPlan plan = LivePlan();
  EXPECT_TRUE(plan.Validate().ok());
  EXPECT_EQ(plan.redecoded_tokens, 1);
  EXPECT_EQ(plan.locked_prefix_tokens(), 30) << "of the 31 overlapping tokens, the last is decoded again";
  EXPECT_EQ(plan.hop_tokens(), 1);
  EXPECT_EQ(plan.WindowStart(0), -124);
  EXPECT_EQ(plan.WindowEnd(0), 4) << "the first frames are final after 4 frames of audio";
  // No crossfade: window k's last 4 frames are final as soon as it is.
  EXPECT_EQ(plan.ContributionBegin(1), 4);
  EXPECT_EQ(plan.FinalAfterWindow(1), plan.WindowEnd(1));
  EXPECT_EQ(plan.WindowCount(4), 1);
  EXPECT_EQ(plan.WindowCount(5), 2);
  EXPECT_NEAR(plan.AlgorithmicLatencySeconds(), 4 / 30.0, 1e-9);
}

TEST(WindowPlanTest, HandoverOffsetStartsAtItsValueAndSlopeAndDiesOut) {
  const double tau = 2.0;
  EXPECT_DOUBLE_EQ(HandoverOffset(0.5, -0.2, tau, 0), 0.5);
  // The derivative at n = 0, by a central difference of the formula.
  const double h = 1e-6;
  auto f = [&](double x) { return (0.5 + (-0.2 + 0.5 / tau) * x) * std::exp(-x / tau); };
  EXPECT_NEAR((f(h) - f(-h)) / (2 * h), -0.2, 1e-6);
  EXPECT_NEAR(HandoverOffset(0.5, -0.2, tau, 1), f(1), 1e-12);
  EXPECT_LT(std::abs(HandoverOffset(1.0, 0.0, tau, 8)), 0.1);
  EXPECT_LT(std::abs(HandoverOffset(1.0, 0.0, tau, 20)), 1e-3);
  EXPECT_DOUBLE_EQ(HandoverOffset(0.0, 0.0, tau, 3), 0.0);
}

TEST(WindowPlanTest, RejectsInconsistentPlans) {
  WindowPlan plan = QualityPlan();
  plan.crossfade_frames = 40;  // > W - S
  EXPECT_FALSE(plan.Validate().ok());
  plan = QualityPlan();
  plan.hop_frames = 90;  // not whole tokens
  EXPECT_FALSE(plan.Validate().ok());
  plan = LowLatencyPlan();
  plan.handover_decay_frames = 2;  // and a crossfade
  EXPECT_FALSE(plan.Validate().ok());
  plan = LivePlan();
  plan.handover_decay_frames = -1;
  EXPECT_FALSE(plan.Validate().ok());
  plan = LivePlan();
  plan.redecoded_tokens = 32;  // more than the 31 overlapping tokens
  EXPECT_FALSE(plan.Validate().ok());
  plan.redecoded_tokens = -1;
  EXPECT_FALSE(plan.Validate().ok());
  plan.redecoded_tokens = 31;  // nothing locked: allowed
  EXPECT_TRUE(plan.Validate().ok());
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
  for (const WindowPlan& plan : {QualityPlan(), LowLatencyPlan(), LivePlan()}) {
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

// Windows that each hold another constant (a jump at every handover, as a
// new window's decoder may put the already delivered frames elsewhere):
// the live plan's handover offset continues the delivered frames, so the
// output never jumps, and it settles on the new windows' value.
TEST(OverlapAddTest, TheHandoverOffsetHidesAJumpBetweenWindows) {
  const WindowPlan plan = LivePlan();
  OverlapAdd ola(plan, 1);
  std::vector<float> out;
  const int windows = 40;
  for (int64_t k = 0; k < windows; ++k) {
    const float level = k < windows / 2 ? static_cast<float>(k % 2) : 5.0f;  // Alternating, then steady.
    ola.AddWindow(k, std::vector<float>(plan.window_frames, level));
    ola.PopFinal(1 << 30, false, &out);
    EXPECT_LE(ola.retained_frames(), static_cast<size_t>(plan.window_frames));
  }
  ASSERT_EQ(out.size(), static_cast<size_t>(plan.WindowEnd(windows - 1)));
  const size_t steady_from = static_cast<size_t>(plan.ContributionBegin(windows / 2));
  double largest_step = 0;
  for (size_t t = 1; t < steady_from; ++t) largest_step = std::max<double>(largest_step, std::abs(out[t] - out[t - 1]));
  EXPECT_LT(largest_step, 0.4) << "windows 1 apart; without the offset every handover steps by 1";
  // The jump to 5 is spread over the following frames, and the output ends
  // on the windows' own value once they agree.
  for (size_t t = steady_from; t < steady_from + 3; ++t) EXPECT_LT(std::abs(out[t] - out[t - 1]), 2.5) << t;
  EXPECT_NEAR(out.back(), 5.0f, 1e-3);
}

// Windows that agree get no offset: the live plan then passes them through.
TEST(OverlapAddTest, WindowsThatAgreeAreDeliveredUnchanged) {
  const WindowPlan plan = LivePlan();
  OverlapAdd ola(plan, 1);
  std::vector<float> out;
  auto ramp = [](int64_t t) { return static_cast<float>(0.25 * static_cast<double>(t) - 3.0); };
  for (int64_t k = 0; k < 12; ++k) {
    std::vector<float> frames(plan.window_frames);
    for (int i = 0; i < plan.window_frames; ++i) frames[i] = ramp(plan.WindowStart(k) + i);
    ola.AddWindow(k, frames);
    ola.PopFinal(1 << 30, false, &out);
  }
  for (size_t t = 0; t < out.size(); ++t) ASSERT_FLOAT_EQ(out[t], ramp(static_cast<int64_t>(t))) << t;
}

// A stream continued from handover_history() delivers what the original did.
TEST(OverlapAddTest, AResumedHandoverContinuesFromItsHistory) {
  const WindowPlan plan = LivePlan();
  auto window = [&](int64_t k) {
    std::vector<float> frames(plan.window_frames * 2);
    for (size_t i = 0; i < frames.size(); ++i) frames[i] = static_cast<float>(std::sin(0.7 * k + 0.01 * i));
    return frames;
  };
  OverlapAdd original(plan, 2);
  std::vector<float> out, history;
  int64_t resume_next_frame = 0;
  for (int64_t k = 0; k < 20; ++k) {
    original.AddWindow(k, window(k));
    original.PopFinal(1 << 30, false, &out);
    if (k == 9) {
      history = original.handover_history();
      resume_next_frame = original.next_frame();
    }
  }
  ASSERT_EQ(history.size(), 4u) << "two frames of two values";
  OverlapAdd resumed(plan, 2, -1, 10, resume_next_frame, history);
  std::vector<float> continued;
  for (int64_t k = 10; k < 20; ++k) {
    resumed.AddWindow(k, window(k));
    resumed.PopFinal(1 << 30, false, &continued);
  }
  ASSERT_EQ(continued.size(), out.size() - resume_next_frame * 2);
  for (size_t i = 0; i < continued.size(); ++i) ASSERT_EQ(continued[i], out[resume_next_frame * 2 + i]) << i;
  // Without the history the first frames after the resume jump.
  OverlapAdd forgetful(plan, 2, -1, 10, resume_next_frame);
  std::vector<float> jumped;
  forgetful.AddWindow(10, window(10));
  forgetful.PopFinal(1 << 30, false, &jumped);
  EXPECT_NE(jumped[0], out[resume_next_frame * 2]);
}

}  // namespace
}  // namespace persona::engine
