#include "core/data/talkshow.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "core/motion/rotation.h"
#include "core/motion/skeleton.h"
#include "core/util/npy.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::data {
namespace {

namespace fs = std::filesystem;
using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr int kPelvisJoint = 0;
constexpr int kHeadJoint = 15;

std::vector<std::string> TalkShowClips() {
  std::vector<std::string> clips;
  const std::optional<std::string> beat2 = testing::Beat2FixtureDir();
  if (!beat2) return clips;
  const fs::path dir = fs::path(*beat2).parent_path() / "talkshow";
  if (!fs::is_directory(dir)) return clips;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() == ".npz") clips.push_back(entry.path().string());
  }
  std::sort(clips.begin(), clips.end());
  return clips;
}

TEST(TalkShowTest, RealClipsBecomeUprightBeat2MotionWithUnknownHands) {
  const std::vector<std::string> clips = TalkShowClips();
  if (clips.empty()) GTEST_SKIP() << "no TalkSHOW fixtures beside the BEAT2 ones (../shared/fixtures/talkshow)";
  for (const std::string& path : clips) {
    SCOPED_TRACE(path);
    absl::StatusOr<ImportedMotion> imported = ReadTalkShowNpz(path);
    ASSERT_THAT(imported, IsOk());
    const motion::MotionClip& clip = imported->clip;
    absl::StatusOr<NpzContents> source = ReadNpzFile(path);
    ASSERT_THAT(source, IsOk());
    ASSERT_EQ(clip.num_frames, source->at("jaw_pose").shape[0]);
    EXPECT_FALSE(imported->Known(motion::BodyPart::kHands));
    EXPECT_TRUE(imported->Known(motion::BodyPart::kUpper));
    EXPECT_TRUE(imported->Known(motion::BodyPart::kFace));
    // Jaw and expressions are the source's; the hands rest.
    const std::vector<float> jaw = *source->at("jaw_pose").ToFloats();
    const std::vector<float> expression = *source->at("expression").ToFloats();
    EXPECT_EQ(clip.expressions, expression);
    for (int t = 0; t < clip.num_frames; ++t) {
      for (int i = 0; i < 3; ++i) ASSERT_EQ(clip.poses[t * motion::kPoseDims + motion::kJawOffset + i], jaw[t * 3 + i]);
      for (int i = motion::kLeftHandOffset; i < motion::kPoseDims; ++i) {
        ASSERT_EQ(clip.poses[t * motion::kPoseDims + i], 0.0f);
      }
    }
    EXPECT_DOUBLE_EQ(clip.trans[0], 0.0);
    EXPECT_DOUBLE_EQ(clip.trans[1], 1.0);
    EXPECT_DOUBLE_EQ(clip.trans[2], 0.0);
    // Upright in BEAT2's frame (y up) and facing +z, as BEAT2's speakers do:
    // the head above the pelvis in every frame, the root's forward axis
    // towards +z.
    const std::vector<float> joints = motion::SmplxSkeleton::Default().ForwardKinematics(clip);
    for (int t = 0; t < clip.num_frames; ++t) {
      const float* frame = joints.data() + static_cast<size_t>(t) * motion::kNumJoints * 3;
      ASSERT_GT(frame[kHeadJoint * 3 + 1] - frame[kPelvisJoint * 3 + 1], 0.3f) << "frame " << t;
      float rotation[9];
      motion::AxisAngleToMatrix(clip.poses.data() + t * motion::kPoseDims, rotation);
      ASSERT_GT(rotation[8], 0.5f) << "frame " << t << ": the root faces away from +z";
    }
  }
}

// A valid TalkSHOW layout of `frames` frames, all zero but the root, which
// faces the camera (a half turn about x in camera space).
NpzContents SyntheticTalkShow(int frames) {
  NpzContents npz;
  std::vector<float> orient(frames * 3, 0.0f);
  for (int t = 0; t < frames; ++t) orient[t * 3] = static_cast<float>(M_PI);
  npz["global_orient"] = NpyArray::FromFloats({frames, 3}, orient);
  npz["body_pose_axis"] = NpyArray::FromFloats({frames, 63}, std::vector<float>(frames * 63, 0.0f));
  for (const char* key : {"jaw_pose", "leye_pose", "reye_pose"}) {
    npz[key] = NpyArray::FromFloats({frames, 3}, std::vector<float>(frames * 3, 0.0f));
  }
  for (const char* key : {"left_hand_pose", "right_hand_pose"}) {
    npz[key] = NpyArray::FromFloats({frames, 12}, std::vector<float>(frames * 12, 0.0f));
  }
  npz["expression"] = NpyArray::FromFloats({frames, 100}, std::vector<float>(frames * 100, 0.0f));
  npz["betas"] = NpyArray::FromFloats({300}, std::vector<float>(300, 0.0f));
  std::vector<float> transl(frames * 3, 0.0f);
  for (int t = 0; t < frames; ++t) transl[t * 3 + 1] = -0.01f * t;  // Rising in the image.
  npz["transl"] = NpyArray::FromFloats({frames, 3}, transl);
  npz["camera_transl"] = NpyArray::FromFloats({3}, {0.5f, -0.7f, 5.0f});
  return npz;
}

TEST(TalkShowTest, TheCameraFramesHalfTurnBecomesBeat2sIdentity) {
  absl::StatusOr<ImportedMotion> imported =
      ReadTalkShowNpzBytes(*WriteNpzBytes(SyntheticTalkShow(4)), "synthetic.npz", 1.2);
  ASSERT_THAT(imported, IsOk());
  for (int t = 0; t < 4; ++t) {
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(imported->clip.poses[t * motion::kPoseDims + i], 0.0f, 1e-5);
    // Up in the image (y down) is up in BEAT2 (y up).
    EXPECT_NEAR(imported->clip.trans[t * 3 + 1], 1.2 + 0.01 * t, 1e-6);
    EXPECT_NEAR(imported->clip.trans[t * 3], 0.0, 1e-6);
    EXPECT_NEAR(imported->clip.trans[t * 3 + 2], 0.0, 1e-6);
  }
}

TEST(TalkShowTest, BadFilesAreErrorsNamingTheFileAndKey) {
  NpzContents missing = SyntheticTalkShow(3);
  missing.erase("expression");
  EXPECT_THAT(ReadTalkShowNpzBytes(*WriteNpzBytes(missing), "a.npz"),
              StatusIs(absl::StatusCode::kInvalidArgument, AllOf(HasSubstr("a.npz"), HasSubstr("'expression'"))));
  NpzContents short_jaw = SyntheticTalkShow(3);
  short_jaw["jaw_pose"] = NpyArray::FromFloats({2, 3}, std::vector<float>(6, 0.0f));
  EXPECT_THAT(ReadTalkShowNpzBytes(*WriteNpzBytes(short_jaw), "b.npz"),
              StatusIs(absl::StatusCode::kInvalidArgument, AllOf(HasSubstr("b.npz"), HasSubstr("'jaw_pose'"),
                                                                  HasSubstr("(2, 3)"))));
  NpzContents not_a_number = SyntheticTalkShow(3);
  std::vector<float> body(3 * 63, 0.0f);
  body[70] = std::numeric_limits<float>::quiet_NaN();
  not_a_number["body_pose_axis"] = NpyArray::FromFloats({3, 63}, body);
  EXPECT_THAT(ReadTalkShowNpzBytes(*WriteNpzBytes(not_a_number), "c.npz"),
              StatusIs(absl::StatusCode::kInvalidArgument, AllOf(HasSubstr("c.npz"), HasSubstr("frame 1"))));
  NpzContents hands = SyntheticTalkShow(3);
  hands["left_hand_pose"] = NpyArray::FromFloats({3, 45}, std::vector<float>(3 * 45, 0.0f));
  EXPECT_THAT(ReadTalkShowNpzBytes(*WriteNpzBytes(hands), "d.npz"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'left_hand_pose'")));
  EXPECT_THAT(ReadTalkShowNpzBytes("not a zip", "e.npz"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("e.npz")));
  EXPECT_THAT(ReadTalkShowNpz("/nonexistent/f.npz"), ::testing::Not(IsOk()));
}

}  // namespace
}  // namespace persona::data
