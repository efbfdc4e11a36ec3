#include "core/engine/frame_finaliser.h"

#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "core/audio/features.h"
#include "core/motion/body_parts.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {
namespace {

constexpr int64_t kNoLimit = std::numeric_limits<int64_t>::max();

// A decoded window in the rest pose whose expressions all hold `value`.
std::vector<float> WindowWithExpressions(const WindowPlan& plan, float value) {
  std::vector<float> poses(motion::kPoseDims, 0.0f), expressions(motion::kNumExpressions, value);
  std::vector<float> window(static_cast<size_t>(plan.window_frames) * motion::kFrameFeatureDims);
  for (int t = 0; t < plan.window_frames; ++t) {
    motion::PoseToFeatureFrame(poses.data(), expressions.data(), window.data() + t * motion::kFrameFeatureDims);
  }
  return window;
}

float Speech(int64_t) { return 0.1f; }  // Loud enough that the avatar never settles.

TEST(FrameFinaliserTest, FramesGoOutInOrderOnceNoLaterWindowCanChangeThem) {
  const WindowPlan plan = QualityPlan();  // W 128, S 96.
  FrameFinaliser finaliser(plan, /*rest_pose=*/{});
  finaliser.AddWindow(0, WindowWithExpressions(plan, 0.2f));
  const std::vector<OutputFrame> first = finaliser.PopFinal(kNoLimit, /*end_of_stream=*/false, Speech);
  ASSERT_EQ(first.size(), static_cast<size_t>(plan.FinalAfterWindow(0))) << "frames 96.. wait for window 1";
  for (size_t i = 0; i < first.size(); ++i) {
    EXPECT_EQ(first[i].index, static_cast<int64_t>(i));
    EXPECT_DOUBLE_EQ(first[i].time_code_seconds,
                     static_cast<double>(audio::MotionFrameStartSample(static_cast<int64_t>(i))) / 16000.0);
    EXPECT_NEAR(first[i].expressions[0], 0.2f, 1e-6);
  }
  EXPECT_TRUE(finaliser.PopFinal(kNoLimit, false, Speech).empty()) << "nothing new is final";

  finaliser.AddWindow(1, WindowWithExpressions(plan, 0.6f));
  // The stream ended at frame 200: every frame below it is final now.
  const std::vector<OutputFrame> rest = finaliser.PopFinal(200, /*end_of_stream=*/true, Speech);
  ASSERT_EQ(rest.size(), 104u);
  EXPECT_EQ(rest.front().index, 96);
  EXPECT_EQ(rest.back().index, 199);
  EXPECT_EQ(finaliser.frames_emitted(), 200);
  // The overlap (frames 96..127) crossfades from window 0 to window 1.
  float previous = 0.2f;
  for (const OutputFrame& frame : rest) {
    const float value = frame.expressions[0];
    EXPECT_GE(value, previous - 1e-6f) << frame.index;
    if (frame.index >= 128) {
      EXPECT_NEAR(value, 0.6f, 1e-6) << frame.index;
    }
    previous = value;
  }
  EXPECT_GT(rest[16].expressions[0], 0.25f);
  EXPECT_LT(rest[16].expressions[0], 0.55f) << "mid-overlap is a blend";
}

TEST(FrameFinaliserTest, HoldsAtMostAWindowAndClearFreesIt) {
  const WindowPlan plan = QualityPlan();
  FrameFinaliser finaliser(plan, {});
  size_t largest = 0;
  for (int64_t k = 0; k < 20; ++k) {
    finaliser.AddWindow(k, WindowWithExpressions(plan, 0.1f * static_cast<float>(k % 3)));
    finaliser.PopFinal(kNoLimit, false, Speech);
    largest = std::max(largest, finaliser.RetainedBytes());
  }
  EXPECT_EQ(finaliser.frames_emitted(), 20 * 96);
  EXPECT_LE(largest, static_cast<size_t>(2 * plan.window_frames) * motion::kFrameFeatureDims * sizeof(double));
  finaliser.Clear();
  EXPECT_EQ(finaliser.RetainedBytes(), 0u);
}

// The live plan's face runs ahead of its body: frame t keeps its own
// expressions and takes the body of frame t - body_delay_frames.
TEST(FrameFinaliserTest, TheLivePlansBodyTrailsItsFaceByTheBodyDelay) {
  const WindowPlan plan = LivePlan();
  ASSERT_GT(plan.body_delay_frames, 0);
  FrameFinaliser finaliser(plan, /*rest_pose=*/{});
  // Every window agrees on every frame: the spine's x rotation and the
  // first expression both tell the frame's index.
  auto window = [&](int64_t k) {
    std::vector<float> frames(static_cast<size_t>(plan.window_frames) * motion::kFrameFeatureDims);
    for (int i = 0; i < plan.window_frames; ++i) {
      const int64_t t = plan.WindowStart(k) + i;
      std::vector<float> poses(motion::kPoseDims, 0.0f), expressions(motion::kNumExpressions, 0.0f);
      poses[3 * 3] = 0.002f * static_cast<float>(t);  // Joint 3 (spine1), about x.
      expressions[0] = 0.01f * static_cast<float>(t);
      motion::PoseToFeatureFrame(poses.data(), expressions.data(), frames.data() + i * motion::kFrameFeatureDims);
    }
    return frames;
  };
  std::vector<OutputFrame> out;
  for (int64_t k = 0; k < 20; ++k) {
    finaliser.AddWindow(k, window(k));
    for (OutputFrame& frame : finaliser.PopFinal(kNoLimit, false, Speech)) out.push_back(std::move(frame));
  }
  ASSERT_EQ(static_cast<int64_t>(out.size()), plan.WindowEnd(19));
  for (const OutputFrame& frame : out) {
    const float t = static_cast<float>(frame.index);
    EXPECT_NEAR(frame.expressions[0], 0.01f * t, 1e-5) << frame.index;
    EXPECT_NEAR(frame.poses[3 * 3], 0.002f * (t - static_cast<float>(plan.body_delay_frames)), 1e-5) << frame.index;
  }
}

}  // namespace
}  // namespace persona::engine
