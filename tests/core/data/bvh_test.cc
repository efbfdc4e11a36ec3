#include "core/data/bvh.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "core/motion/bvh_export.h"
#include "core/motion/skeleton.h"
#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::data {
namespace {

namespace fs = std::filesystem;
using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr char kSmallBvh[] = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 90 2 10 20 30 4 5 6
1.5 91 2.5 11 21 31 7 8 9
)";

TEST(BvhParseTest, ReadsJointsChannelsAndFrames) {
  absl::StatusOr<BvhMotion> bvh = ParseBvh(kSmallBvh, "small.bvh");
  ASSERT_THAT(bvh, IsOk());
  ASSERT_EQ(bvh->joints.size(), 2u);
  EXPECT_EQ(bvh->joints[0].name, "Hips");
  EXPECT_EQ(bvh->joints[1].name, "Spine");
  EXPECT_EQ(bvh->joints[1].parent, 0);
  EXPECT_EQ(bvh->joints[1].offset[1], 10);
  EXPECT_EQ(bvh->joints[0].channels.size(), 6u);
  EXPECT_EQ(bvh->joints[0].channels[3], BvhChannel::kZrotation);
  EXPECT_EQ(bvh->joints[1].channels[0], BvhChannel::kXrotation);
  EXPECT_EQ(bvh->joints[1].first_channel, 6);
  EXPECT_EQ(bvh->channels_per_frame, 9);
  EXPECT_EQ(bvh->num_frames, 2);
  EXPECT_NEAR(bvh->frame_time_seconds, 1.0 / 30, 1e-6);
  ASSERT_EQ(bvh->values.size(), 18u);
  EXPECT_FLOAT_EQ(bvh->values[9 + 8], 9.0f);
}

TEST(BvhParseTest, MalformedFilesNameTheFileLineAndFault) {
  struct Case {
    std::string text;
    std::string message;
  };
  const std::string good = kSmallBvh;
  const std::vector<Case> cases = {
      {"", "bad.bvh:1: expected 'HIERARCHY'"},
      {absl::StrReplaceAll(good, {{"  JOINT Spine\n  {", "  JOINT Spine\n  ["}}),
       "bad.bvh:7: expected '{' after joint 'Spine'"},
      {absl::StrReplaceAll(good, {{"Xrotation Yrotation Zrotation", "Xrotation Wrotation Zrotation"}}),
       "bad.bvh:9: unknown channel 'Wrotation' in joint 'Spine'"},
      {absl::StrReplaceAll(good, {{"Xrotation Yrotation Zrotation", "Xrotation Xrotation Zrotation"}}),
       "bad.bvh:9: channel 'Xrotation' twice"},
      {absl::StrReplaceAll(good, {{"CHANNELS 3", "CHANNELS 7"}}), "bad.bvh:9: joint 'Spine' declares 7 channels"},
      {absl::StrReplaceAll(good, {{"JOINT Spine", "JOINT Hips"}}), "bad.bvh:6: joint name 'Hips' is used twice"},
      {absl::StrReplaceAll(good, {{"OFFSET 0 10 0\n    CHANNELS", "OFFSET 0 x 0\n    CHANNELS"}}),
       "bad.bvh:8: expected a finite number for the offset of joint 'Spine', got 'x'"},
      {absl::StrReplaceAll(good, {{"Frames: 2", "Frames: 3"}}),
       "bad.bvh:21: expected a finite number for frame 2 (of 3, 9 values each), got the end of the file"},
      {absl::StrReplaceAll(good, {{"7 8 9", "7 8 9 10"}}), "bad.bvh:20: more values than Frames (2) x 9 channels"},
      {absl::StrReplaceAll(good, {{"7 8 9", "7 nan 9"}}), "bad.bvh:20: expected a finite number for frame 1"},
      {absl::StrReplaceAll(good, {{"Frames: 2", "Frames: 99999999"}}), "bad.bvh:17: Frames is 99999999; allowed 1.."},
      {absl::StrReplaceAll(good, {{"Frame Time: 0.0333333", "Frame Time: 0"}}), "bad.bvh:18: Frame Time is 0 s"},
      {absl::StrReplaceAll(good, {{"MOTION", "MOTON"}}), "bad.bvh:16: expected 'MOTION' after the hierarchy"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.message);
    EXPECT_THAT(ParseBvh(c.text, "bad.bvh"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(c.message)));
  }
  // Every truncation of a good file is an error or a file, never a crash.
  for (size_t size = 0; size < good.size(); ++size) {
    absl::StatusOr<BvhMotion> parsed = ParseBvh(good.substr(0, size), "cut.bvh");
    if (!parsed.ok()) {
      EXPECT_THAT(parsed.status().message(), HasSubstr("cut.bvh:"));
    }
  }
  BvhLimits few_joints;
  few_joints.max_joints = 1;
  EXPECT_THAT(ParseBvh(good, "big.bvh", few_joints), StatusIs(absl::StatusCode::kInvalidArgument,
                                                              HasSubstr("big.bvh:6: more than 1 joints")));
}

// ----------------------------------------------------------------- rigs

using Mat3 = std::array<double, 9>;
using Vec3 = std::array<double, 3>;

Mat3 Mul(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) c[i * 3 + j] += a[i * 3 + k] * b[k * 3 + j];
  return c;
}
Vec3 Apply(const Mat3& a, const Vec3& v) {
  Vec3 out{};
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) out[i] += a[i * 3 + k] * v[k];
  return out;
}
Mat3 AboutAxis(int axis, double degrees) {
  const double c = std::cos(degrees * M_PI / 180), s = std::sin(degrees * M_PI / 180);
  if (axis == 0) return {1, 0, 0, 0, c, -s, 0, s, c};
  if (axis == 1) return {c, 0, s, 0, 1, 0, -s, 0, c};
  return {c, -s, 0, s, c, 0, 0, 0, 1};
}

// Mixamo's names for the SMPL-X joints (empty: not in the rig).
constexpr const char* kMixamoNames[motion::kNumJoints] = {
    "Hips", "LeftUpLeg", "RightUpLeg", "Spine", "LeftLeg", "RightLeg", "Spine1", "LeftFoot", "RightFoot", "Spine2",
    "LeftToeBase", "RightToeBase", "Neck", "LeftShoulder", "RightShoulder", "Head", "LeftArm", "RightArm",
    "LeftForeArm", "RightForeArm", "LeftHand", "RightHand", "", "", "",
    "LeftHandIndex1", "LeftHandIndex2", "LeftHandIndex3", "LeftHandMiddle1", "LeftHandMiddle2", "LeftHandMiddle3",
    "LeftHandPinky1", "LeftHandPinky2", "LeftHandPinky3", "LeftHandRing1", "LeftHandRing2", "LeftHandRing3",
    "LeftHandThumb1", "LeftHandThumb2", "LeftHandThumb3",
    "RightHandIndex1", "RightHandIndex2", "RightHandIndex3", "RightHandMiddle1", "RightHandMiddle2", "RightHandMiddle3",
    "RightHandPinky1", "RightHandPinky2", "RightHandPinky3", "RightHandRing1", "RightHandRing2", "RightHandRing3",
    "RightHandThumb1", "RightHandThumb2", "RightHandThumb3"};

// A rig built from the SMPL-X skeleton in centimetres, with Mixamo names
// and random ZYX rotations; `world` turns the whole rig (e.g. z up), and
// `a_pose` lowers both arms 45 degrees in its rest. Keeps its own forward
// kinematics, the reference a retargeted clip must reproduce.
struct TestRig {
  struct Joint {
    std::string name;
    int parent = -1;
    int smplx = -1;  // The SMPL-X joint it stands for; -1 for an extra one.
    Vec3 offset{};
  };
  std::vector<Joint> joints;
  std::vector<std::vector<Vec3>> euler_zyx_degrees;  // Per frame, per joint.
  Vec3 root_start{};
  Mat3 world{1, 0, 0, 0, 1, 0, 0, 0, 1};

  TestRig(int frames, const Mat3& world_rotation, bool a_pose, bool split_neck) : world(world_rotation) {
    const auto& rest = motion::SmplxSkeleton::Default().rest_joints();
    std::array<int, motion::kNumJoints> rig_of{};
    rig_of.fill(-1);
    // BVH lists joints depth first; SMPL-X's order is not.
    std::vector<int> order, stack{0};
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      order.push_back(k);
      for (int child = motion::kNumJoints - 1; child > 0; --child) {
        if (motion::JointParent(child) == k) stack.push_back(child);
      }
    }
    for (int k : order) {
      if (kMixamoNames[k][0] == '\0') continue;
      const int parent = motion::JointParent(k);
      Vec3 offset;
      for (int i = 0; i < 3; ++i) offset[i] = 100.0 * (rest[3 * k + i] - (parent < 0 ? 0.0f : rest[3 * parent + i]));
      // A-pose: every bone below a shoulder turns down by 45 degrees.
      bool below_left = false, below_right = false;
      for (int a = parent; a >= 0; a = motion::JointParent(a)) {
        below_left = below_left || a == 16;
        below_right = below_right || a == 17;
      }
      if (a_pose && below_left) offset = Apply(AboutAxis(2, -45), offset);
      if (a_pose && below_right) offset = Apply(AboutAxis(2, 45), offset);
      offset = Apply(world, offset);
      int rig_parent = parent < 0 ? -1 : rig_of[parent];
      if (split_neck && k == 15) {  // Head: a Neck1 halfway along the neck bone.
        const Vec3 half = {offset[0] / 2, offset[1] / 2, offset[2] / 2};
        joints.push_back({"mixamorig:Neck1", rig_parent, -1, half});
        rig_parent = static_cast<int>(joints.size()) - 1;
        offset = half;
      }
      rig_of[k] = static_cast<int>(joints.size());
      joints.push_back({absl::StrCat("mixamorig:", kMixamoNames[k]), rig_parent, k, offset});
    }
    root_start = Apply(world, {20, 100 * -rest[1] + 95, -30});  // Somewhere off the origin.
    std::mt19937 random(7);
    std::uniform_real_distribution<double> angle(-40, 40);
    for (int t = 0; t < frames; ++t) {
      std::vector<Vec3> frame(joints.size());
      for (size_t j = 0; j < joints.size(); ++j) {
        // An extra joint holds still: SMPL-X's one neck bone cannot bend in
        // its middle, so only then are the rig's positions reachable.
        frame[j] = joints[j].smplx < 0 ? Vec3{0, 0, 0} : Vec3{angle(random), angle(random), angle(random)};
      }
      euler_zyx_degrees.push_back(frame);
    }
  }

  Vec3 RootPosition(int t) const { return {root_start[0], root_start[1], root_start[2] + 5.0 * t}; }

  std::string Bvh(double frame_time_seconds) const {
    std::string text = "HIERARCHY\n";
    std::vector<int> depth(joints.size(), 0);
    for (size_t j = 0; j < joints.size(); ++j) {
      if (j > 0) {
        // Close the joints that are not ancestors of this one.
        int open = depth[j - 1];
        depth[j] = depth[joints[j].parent] + 1;
        for (int d = open; d >= depth[j]; --d) absl::StrAppend(&text, std::string(d, ' '), "}\n");
      }
      const Joint& joint = joints[j];
      absl::StrAppend(&text, std::string(depth[j], ' '), j == 0 ? "ROOT " : "JOINT ", joint.name, "\n",
                      std::string(depth[j], ' '), "{\n", "OFFSET ", joint.offset[0], " ", joint.offset[1], " ",
                      joint.offset[2], "\n",
                      j == 0 ? "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
                             : "CHANNELS 3 Zrotation Yrotation Xrotation\n");
    }
    for (int d = depth.back(); d >= 0; --d) absl::StrAppend(&text, "}\n");
    absl::StrAppend(&text, "MOTION\nFrames: ", euler_zyx_degrees.size(), "\nFrame Time: ", frame_time_seconds, "\n");
    for (size_t t = 0; t < euler_zyx_degrees.size(); ++t) {
      const Vec3 root = RootPosition(static_cast<int>(t));
      absl::StrAppend(&text, root[0], " ", root[1], " ", root[2]);
      for (const Vec3& e : euler_zyx_degrees[t]) absl::StrAppend(&text, " ", e[0], " ", e[1], " ", e[2]);
      absl::StrAppend(&text, "\n");
    }
    return text;
  }

  // World positions (SMPL-X axes, metres, relative to the hips) of the
  // joints standing for SMPL-X joints, indexed by SMPL-X joint.
  std::array<Vec3, motion::kNumJoints> Positions(int t) const {
    std::vector<Mat3> rotation(joints.size());
    std::vector<Vec3> position(joints.size());
    for (size_t j = 0; j < joints.size(); ++j) {
      const Vec3& e = euler_zyx_degrees[t][j];
      const Mat3 local = Mul(Mul(AboutAxis(2, e[0]), AboutAxis(1, e[1])), AboutAxis(0, e[2]));
      const int p = joints[j].parent;
      rotation[j] = p < 0 ? local : Mul(rotation[p], local);
      const Vec3 step = p < 0 ? RootPosition(t) : Apply(rotation[p], joints[j].offset);
      for (int i = 0; i < 3; ++i) position[j][i] = (p < 0 ? 0.0 : position[p][i]) + step[i];
    }
    const Mat3 to_smplx = {world[0], world[3], world[6], world[1], world[4], world[7], world[2], world[5], world[8]};
    std::array<Vec3, motion::kNumJoints> out{};
    for (size_t j = 0; j < joints.size(); ++j) {
      if (joints[j].smplx < 0) continue;
      Vec3 relative;
      for (int i = 0; i < 3; ++i) relative[i] = (position[j][i] - position[0][i]) / 100.0;
      out[joints[j].smplx] = Apply(to_smplx, relative);
    }
    return out;
  }
};

constexpr Mat3 kYUp = {1, 0, 0, 0, 1, 0, 0, 0, 1};

// The largest distance between the retargeted clip's SMPL-X joints and the
// rig's (both relative to the pelvis), over the rig's frames.
double WorstJointError(const TestRig& rig, const motion::MotionClip& clip) {
  const std::vector<float> positions = motion::SmplxSkeleton::Default().ForwardKinematics(clip);
  double worst = 0;
  for (int t = 0; t < clip.num_frames; ++t) {
    const std::array<Vec3, motion::kNumJoints> expected = rig.Positions(t);
    const float* frame = positions.data() + static_cast<size_t>(t) * motion::kNumJoints * 3;
    for (int k = 0; k < motion::kNumJoints; ++k) {
      if (kMixamoNames[k][0] == '\0') continue;
      for (int i = 0; i < 3; ++i) worst = std::max(worst, std::abs((frame[3 * k + i] - frame[i]) - expected[k][i]));
    }
  }
  return worst;
}

TEST(BvhRetargetTest, MixamoRigReproducesTheRigsJointPositions) {
  const TestRig rig(12, kYUp, /*a_pose=*/false, /*split_neck=*/false);
  absl::StatusOr<ImportedMotion> imported = ReadBvhBytes(rig.Bvh(1.0 / 30), "mixamo.bvh");
  ASSERT_THAT(imported, IsOk());
  EXPECT_EQ(imported->clip.num_frames, 12);
  EXPECT_TRUE(imported->Known(motion::BodyPart::kHands));
  EXPECT_TRUE(imported->Known(motion::BodyPart::kUpper));
  EXPECT_TRUE(imported->Known(motion::BodyPart::kLower));
  EXPECT_FALSE(imported->Known(motion::BodyPart::kFace));
  EXPECT_LT(WorstJointError(rig, imported->clip), 1e-4);
  // 5 cm forward per frame in the rig is 5 cm in SMPL-X (same proportions),
  // starting at the origin, standing on the floor.
  EXPECT_NEAR(imported->clip.trans[2], 0.0, 1e-9);
  EXPECT_NEAR(imported->clip.trans[3 * 11 + 2], 0.55, 1e-4);
  EXPECT_NEAR(imported->clip.trans[3 * 11 + 0], 0.0, 1e-4);
  // The jaw and expressions rest.
  for (int t = 0; t < imported->clip.num_frames; ++t) {
    for (int i = 0; i < 3; ++i) EXPECT_EQ(imported->clip.poses[t * motion::kPoseDims + motion::kJawOffset + i], 0.0f);
  }
}

TEST(BvhRetargetTest, ZUpAPoseRigWithExtraJointsGivesTheSameMotion) {
  // z up (a quarter turn about x), arms lowered in the rest pose, a second
  // neck joint: the world-space retarget must not care.
  const TestRig rig(8, AboutAxis(0, 90), /*a_pose=*/true, /*split_neck=*/true);
  absl::StatusOr<ImportedMotion> imported = ReadBvhBytes(rig.Bvh(1.0 / 30), "zup.bvh");
  ASSERT_THAT(imported, IsOk());
  // Within 5 mm, not exactly: one bone direction leaves the twist about the
  // upper arm open, and SMPL-X's arm bones are not quite level.
  EXPECT_LT(WorstJointError(rig, imported->clip), 5e-3);
  const TestRig t_pose(8, kYUp, /*a_pose=*/false, /*split_neck=*/true);
  absl::StatusOr<ImportedMotion> t_posed = ReadBvhBytes(t_pose.Bvh(1.0 / 30), "tpose.bvh");
  ASSERT_THAT(t_posed, IsOk());
  EXPECT_LT(WorstJointError(t_pose, t_posed->clip), 1e-4);
}

TEST(BvhRetargetTest, SixtyFpsIsResampledToThirty) {
  const TestRig rig(13, kYUp, false, false);
  absl::StatusOr<ImportedMotion> at60 = ReadBvhBytes(rig.Bvh(1.0 / 60), "60fps.bvh");
  absl::StatusOr<ImportedMotion> at30 = ReadBvhBytes(rig.Bvh(1.0 / 30), "30fps.bvh");
  ASSERT_THAT(at60, IsOk());
  ASSERT_THAT(at30, IsOk());
  ASSERT_EQ(at60->clip.num_frames, 7);  // 0.2 s.
  for (int t = 0; t < 7; ++t) {
    for (int d = 0; d < motion::kPoseDims; ++d) {
      ASSERT_NEAR(at60->clip.poses[t * motion::kPoseDims + d], at30->clip.poses[2 * t * motion::kPoseDims + d], 1e-4)
          << "frame " << t << " value " << d;
    }
  }
}

TEST(BvhRetargetTest, RigWithoutFingersHasUnknownHandsAndAMissingArmIsNamed) {
  TestRig rig(3, kYUp, false, false);
  std::string bvh = rig.Bvh(1.0 / 30);
  // Rename the fingers away: hands unknown, the rest imports.
  std::string no_fingers = absl::StrReplaceAll(bvh, {{"HandIndex", "HandPointer"}});
  absl::StatusOr<ImportedMotion> imported = ReadBvhBytes(no_fingers, "nofingers.bvh");
  ASSERT_THAT(imported, IsOk());
  EXPECT_FALSE(imported->Known(motion::BodyPart::kHands));
  for (int d = motion::kLeftHandOffset; d < motion::kPoseDims; ++d) EXPECT_EQ(imported->clip.poses[d], 0.0f);
  std::string no_forearm = absl::StrReplaceAll(bvh, {{"LeftForeArm", "LeftElbowBone"}});
  EXPECT_THAT(ReadBvhBytes(no_forearm, "noforearm.bvh"),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("noforearm.bvh: cannot map SMPL-X joints left_elbow (tried leftforearm"),
                             HasSubstr("mixamorig:LeftElbowBone"))));
}

// The rig's own forward kinematics (file axes and units) of frame `t`.
std::vector<Vec3> RigPositions(const BvhMotion& bvh, int t) {
  std::vector<Mat3> rotation(bvh.joints.size());
  std::vector<Vec3> position(bvh.joints.size());
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    const BvhJoint& joint = bvh.joints[j];
    Mat3 local = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    Vec3 offset = joint.offset;
    bool positioned = false;
    for (size_t c = 0; c < joint.channels.size(); ++c) {
      const double value = bvh.values[static_cast<size_t>(t) * bvh.channels_per_frame + joint.first_channel + c];
      const int axis = static_cast<int>(joint.channels[c]) % 3;
      if (joint.channels[c] <= BvhChannel::kZposition) {
        if (!positioned) offset = {0, 0, 0};
        positioned = true;
        offset[axis] = value;
      } else {
        local = Mul(local, AboutAxis(axis, value));
      }
    }
    const int p = joint.parent;
    rotation[j] = p < 0 ? local : Mul(rotation[p], local);
    const Vec3 step = p < 0 ? offset : Apply(rotation[p], offset);
    for (int i = 0; i < 3; ++i) position[j][i] = (p < 0 ? 0.0 : position[p][i]) + step[i];
  }
  return position;
}

TEST(BvhRetargetTest, ZeggsLimbsPointWhereTheRigsDo) {
  const std::optional<std::string> beat2 = testing::Beat2FixtureDir();
  const fs::path path = beat2 ? fs::path(*beat2).parent_path() / "zeggs" / "067_Speech_2_x_1_0.bvh" : fs::path();
  if (!beat2 || !fs::exists(path)) GTEST_SKIP() << "no ZEGGS fixture (../shared/fixtures/zeggs)";
  absl::StatusOr<std::string> text = ReadFileToString(path.string());
  ASSERT_THAT(text, IsOk());
  absl::StatusOr<BvhMotion> bvh = ParseBvh(*text, "zeggs.bvh");
  ASSERT_THAT(bvh, IsOk());
  absl::StatusOr<ImportedMotion> imported = RetargetBvhToSmplx(*bvh, "zeggs.bvh");
  ASSERT_THAT(imported, IsOk());
  auto rig_index = [&](const std::string& name) {
    for (size_t j = 0; j < bvh->joints.size(); ++j) {
      if (bvh->joints[j].name == name) return static_cast<int>(j);
    }
    ADD_FAILURE() << "no rig joint " << name;
    return 0;
  };
  // Upper arms, forearms, thighs and shins: SMPL-X joint pairs and the rig's.
  const std::vector<std::pair<std::array<int, 2>, std::array<std::string, 2>>> bones = {
      {{16, 18}, {"LeftArm", "LeftForeArm"}},   {{18, 20}, {"LeftForeArm", "LeftHand"}},
      {{17, 19}, {"RightArm", "RightForeArm"}}, {{19, 21}, {"RightForeArm", "RightHand"}},
      {{1, 4}, {"LeftUpLeg", "LeftLeg"}},       {{4, 7}, {"LeftLeg", "LeftFoot"}},
      {{2, 5}, {"RightUpLeg", "RightLeg"}},     {{5, 8}, {"RightLeg", "RightFoot"}}};
  const std::vector<float> positions = motion::SmplxSkeleton::Default().ForwardKinematics(imported->clip);
  double worst_degrees = 0;
  for (int t = 0; t < imported->clip.num_frames; t += 97) {
    const std::vector<Vec3> rig = RigPositions(*bvh, t);
    const float* smplx = positions.data() + static_cast<size_t>(t) * motion::kNumJoints * 3;
    for (const auto& [pair, names] : bones) {
      Vec3 a, b;
      const Vec3& from = rig[rig_index(names[0])];
      const Vec3& to = rig[rig_index(names[1])];
      for (int i = 0; i < 3; ++i) {
        a[i] = smplx[3 * pair[1] + i] - smplx[3 * pair[0] + i];
        b[i] = to[i] - from[i];  // ZEGGS is y up, facing +z: SMPL-X's axes.
      }
      const double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
      const double norms =
          std::sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]));
      const double cosine = dot / norms;
      worst_degrees = std::max(worst_degrees, std::acos(std::min(1.0, cosine)) * 180 / M_PI);
    }
  }
  EXPECT_LT(worst_degrees, 0.5);
}

TEST(BvhRetargetTest, ZeggsCaptureBecomesUprightSpeakerMotion) {
  const std::optional<std::string> beat2 = testing::Beat2FixtureDir();
  const fs::path path = beat2 ? fs::path(*beat2).parent_path() / "zeggs" / "067_Speech_2_x_1_0.bvh" : fs::path();
  if (!beat2 || !fs::exists(path)) GTEST_SKIP() << "no ZEGGS fixture (../shared/fixtures/zeggs)";
  absl::StatusOr<ImportedMotion> imported = ReadBvh(path.string());
  ASSERT_THAT(imported, IsOk());
  const motion::MotionClip& clip = imported->clip;
  EXPECT_EQ(clip.num_frames, 2065);
  EXPECT_TRUE(imported->Known(motion::BodyPart::kHands));
  EXPECT_FALSE(imported->Known(motion::BodyPart::kFace));
  const std::vector<float> positions = motion::SmplxSkeleton::Default().ForwardKinematics(clip);
  auto at = [&](int t, int joint, int axis) {
    return positions[(static_cast<size_t>(t) * motion::kNumJoints + joint) * 3 + axis];
  };
  double lowest_foot = 1e9, wrist_travel = 0, finger_angle = 0, wrist_below_shoulder = 0;
  int hands_below_head = 0;
  for (int t = 0; t < clip.num_frames; ++t) {
    // Upright: the head well above the pelvis; standing on the floor.
    ASSERT_GT(at(t, 15, 1) - at(t, 0, 1), 0.4) << "frame " << t;
    lowest_foot = std::min<double>(lowest_foot, std::min(at(t, 10, 1), at(t, 11, 1)));
    // A speaker's hands gesture below the head, and the arms are not held
    // out level (the rig's T-pose rest).
    hands_below_head += at(t, 20, 1) < at(t, 15, 1) && at(t, 21, 1) < at(t, 15, 1);
    wrist_below_shoulder += (at(t, 16, 1) - at(t, 20, 1)) + (at(t, 17, 1) - at(t, 21, 1));
    if (t > 0) {
      double step = 0;
      for (int i = 0; i < 3; ++i) step += std::pow(at(t, 21, i) - at(t - 1, 21, i), 2);
      wrist_travel += std::sqrt(step);
    }
    for (int d = motion::kLeftHandOffset; d < motion::kPoseDims; ++d) {
      finger_angle += std::abs(clip.poses[static_cast<size_t>(t) * motion::kPoseDims + d]);
    }
  }
  EXPECT_NEAR(lowest_foot, 0.0, 0.12);
  EXPECT_GT(hands_below_head, clip.num_frames * 9 / 10);
  EXPECT_GT(wrist_below_shoulder / (2 * clip.num_frames), 0.1);
  // The right wrist moves at a speaker's pace (0.05..1 m/s on average).
  const double wrist_speed = wrist_travel / (clip.num_frames / 30.0);
  EXPECT_GT(wrist_speed, 0.05);
  EXPECT_LT(wrist_speed, 1.0);
  EXPECT_GT(finger_angle / clip.num_frames, 0.5);  // The fingers are posed, not at rest.
  // Faces the camera (+z) on average: the left hip is on +x.
  double left_x = 0;
  for (int t = 0; t < clip.num_frames; ++t) left_x += at(t, 1, 0) - at(t, 2, 0);
  EXPECT_GT(left_x / clip.num_frames, 0.05);
}

// persona-client's own BVH export (SMPL-X joint names, where "left_shoulder"
// is the upper arm, not Mixamo's collar) comes back as the motion it was.
TEST(BvhRetargetTest, TheProjectsOwnExportReimportsAsTheSameMotion) {
  PERSONA_REQUIRE_FIXTURE(npz, "2_scott_0_1_1.npz");
  PERSONA_ASSERT_OK_AND_ASSIGN(motion::MotionClip full, motion::ReadBeat2Npz(npz));
  const motion::MotionClip clip = motion::SliceMotionClip(full, 0, 90);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bvh, motion::MotionClipToBvh(clip));
  absl::StatusOr<ImportedMotion> imported = ReadBvhBytes(bvh, "export.bvh");
  ASSERT_THAT(imported, IsOk());
  EXPECT_TRUE(imported->Known(motion::BodyPart::kHands));
  ASSERT_EQ(imported->clip.num_frames, clip.num_frames);
  const motion::SmplxSkeleton& skeleton = motion::SmplxSkeleton::Default();
  const std::vector<float> expected = skeleton.ForwardKinematics(clip);
  const std::vector<float> actual = skeleton.ForwardKinematics(imported->clip);
  // Joint positions relative to the pelvis (the import re-roots the path).
  double worst = 0;
  for (int t = 0; t < clip.num_frames; ++t) {
    const float* e = &expected[3 * motion::kNumJoints * t];
    const float* a = &actual[3 * motion::kNumJoints * t];
    for (int k = 0; k < motion::kNumJoints; ++k) {
      if (k == motion::kJawJoint || k == motion::kLeftEyeJoint || k == motion::kRightEyeJoint) continue;
      for (int i = 0; i < 3; ++i) {
        worst = std::max<double>(worst, std::abs((a[3 * k + i] - a[i]) - (e[3 * k + i] - e[i])));
      }
    }
  }
  EXPECT_LT(worst, 1e-3) << "metres, worst joint relative to the pelvis";
}


}  // namespace
}  // namespace persona::data
