#include "core/engine/window_scheduler.h"

#include <numeric>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace persona::engine {
namespace {

using ::testing::ElementsAreArray;

constexpr int kFace = static_cast<int>(motion::BodyPart::kFace);

// A decoded window whose tokens count up from `first` (content) and, for
// the styled parts, 2 style layers per token.
model::WindowResult Decoded(const WindowPlan& plan, int32_t first) {
  model::WindowResult result;
  const int tokens = plan.window_frames / plan.downsample;
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    result.content_tokens[part].resize(tokens);
    std::iota(result.content_tokens[part].begin(), result.content_tokens[part].end(), first + 1000 * part);
    if (part != kFace) {
      result.style_tokens[part].resize(2 * tokens);
      std::iota(result.style_tokens[part].begin(), result.style_tokens[part].end(), 50000 + first);
    }
  }
  return result;
}

TEST(WindowSchedulerTest, AWindowGoesOnceItsAudioIsInAndOneAtATime) {
  const WindowPlan plan = QualityPlan();  // W 128, S 96.
  WindowScheduler scheduler(plan, /*session_seed=*/7);
  EXPECT_FALSE(scheduler.NextWindowReady(127));
  EXPECT_TRUE(scheduler.NextWindowReady(128));
  EXPECT_EQ(scheduler.OnSubmitted(), 96) << "window 1 reads from frame 96 on";
  EXPECT_TRUE(scheduler.in_flight());
  EXPECT_FALSE(scheduler.NextWindowReady(10000)) << "one window in the model at a time";
  scheduler.OnDecoded(Decoded(plan, 0));
  EXPECT_EQ(scheduler.next_window(), 1);
  EXPECT_FALSE(scheduler.NextWindowReady(223));
  EXPECT_TRUE(scheduler.NextWindowReady(224));
}

TEST(WindowSchedulerTest, TheNextWindowLocksThePreviousOverlapsTokensAndStyle) {
  const WindowPlan plan = QualityPlan();
  WindowScheduler scheduler(plan, 7);
  model::WindowRequest first;
  scheduler.FillCarryOver(&first);
  for (const auto& locked : first.locked_tokens) EXPECT_TRUE(locked.empty()) << "window 0 has no prefix";
  scheduler.OnSubmitted();
  scheduler.OnDecoded(Decoded(plan, 0));
  model::WindowRequest second;
  scheduler.FillCarryOver(&second);
  const int hop = plan.hop_tokens(),
            locked = plan.locked_prefix_tokens();  // 24, 8
  ASSERT_EQ(locked, 8);
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    std::vector<int32_t> expected(locked);
    std::iota(expected.begin(), expected.end(), hop + 1000 * part);
    EXPECT_THAT(second.locked_tokens[part], ElementsAreArray(expected)) << part;
    if (part != kFace) {
      std::vector<int32_t> style(2 * locked);
      std::iota(style.begin(), style.end(), 50000 + 2 * hop);
      EXPECT_THAT(second.locked_style_tokens[part], ElementsAreArray(style)) << part;
    }
  }
  EXPECT_TRUE(second.locked_style_tokens[kFace].empty()) << "the face has no style tokens";
}

TEST(WindowSchedulerTest, SeedsFollowFromTheSessionSeedAndTheWindowAlone) {
  const WindowPlan plan = QualityPlan();
  WindowScheduler a(plan, 7), b(plan, 7), other(plan, 8);
  model::WindowRequest ra, rb, ro;
  a.FillCarryOver(&ra);
  b.FillCarryOver(&rb);
  other.FillCarryOver(&ro);
  EXPECT_EQ(ra.seed, rb.seed);
  EXPECT_EQ(ra.seed, WindowSeed(7, 0));
  EXPECT_NE(ra.seed, ro.seed);
  EXPECT_NE(WindowSeed(7, 0), WindowSeed(7, 1));
}

TEST(WindowSchedulerTest, AtTheEndOfAudioTheRemainingWindowsGoWithoutWaiting) {
  const WindowPlan plan = QualityPlan();
  WindowScheduler scheduler(plan, 7);
  scheduler.SetTotalFrames(200);  // Two windows: 0..127 and 96..223.
  EXPECT_TRUE(scheduler.NextWindowReady(0)) << "padding stands in for the audio that will not come";
  EXPECT_FALSE(scheduler.complete());
  for (int k = 0; k < 2; ++k) {
    ASSERT_TRUE(scheduler.NextWindowReady(200));
    scheduler.OnSubmitted();
    EXPECT_FALSE(scheduler.complete()) << "window " << k << " is in the model";
    scheduler.OnDecoded(Decoded(plan, 0));
  }
  EXPECT_FALSE(scheduler.NextWindowReady(200));
  EXPECT_TRUE(scheduler.complete());

  WindowScheduler empty(plan, 7);
  empty.SetTotalFrames(0);
  EXPECT_TRUE(empty.complete()) << "no audio, no window";
  EXPECT_FALSE(empty.NextWindowReady(0));
}

TEST(WindowSchedulerTest, TheLowLatencyPlansFirstWindowIsMostlyPreroll) {
  const WindowPlan plan = LowLatencyPlan();
  WindowScheduler scheduler(plan, 7);
  EXPECT_EQ(scheduler.next_window_start(), -112);
  EXPECT_TRUE(scheduler.NextWindowReady(16));
  EXPECT_EQ(scheduler.OnSubmitted(), 0) << "window 1 starts in pre-roll too";
}

}  // namespace
}  // namespace persona::engine
