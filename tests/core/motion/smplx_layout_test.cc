#include "core/motion/smplx_layout.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>
#include <string>

namespace persona::motion {
namespace {

TEST(SmplxLayoutTest, JointNamesFollowBeat2Order) {
  EXPECT_STREQ(JointName(0), "pelvis");
  EXPECT_STREQ(JointName(15), "head");
  EXPECT_STREQ(JointName(20), "left_wrist");
  EXPECT_STREQ(JointName(22), "jaw");
  EXPECT_STREQ(JointName(23), "left_eye_smplhf");
  EXPECT_STREQ(JointName(25), "left_index1");
  EXPECT_STREQ(JointName(37), "left_thumb1");
  EXPECT_STREQ(JointName(54), "right_thumb3");
  EXPECT_STREQ(JointName(55), "");
  EXPECT_STREQ(JointName(-1), "");
  std::set<std::string> names;
  for (int j = 0; j < kNumJoints; ++j) names.insert(JointName(j));
  EXPECT_EQ(names.size(), static_cast<size_t>(kNumJoints));
}

TEST(SmplxLayoutTest, KinematicTreeIsRootedAndTopologicallyOrdered) {
  EXPECT_EQ(JointParent(0), -1);
  for (int j = 1; j < kNumJoints; ++j) {
    EXPECT_GE(JointParent(j), 0) << j;
    EXPECT_LT(JointParent(j), j) << "parents precede children: " << j;
  }
  EXPECT_EQ(JointParent(22), 15);  // Jaw and eyes hang off the head.
  EXPECT_EQ(JointParent(23), 15);
  EXPECT_EQ(JointParent(20), 18);  // Left wrist -> left elbow.
  // Each finger chains wrist -> 1 -> 2 -> 3; left fingers on the left wrist.
  for (int finger = 0; finger < 10; ++finger) {
    const int first = 25 + 3 * finger;
    EXPECT_EQ(JointParent(first), finger < 5 ? 20 : 21) << first;
    EXPECT_EQ(JointParent(first + 1), first);
    EXPECT_EQ(JointParent(first + 2), first + 1);
  }
}

TEST(SmplxLayoutTest, PoseOffsetsMatchBeat2Layout) {
  EXPECT_EQ(kPoseDims, 165);
  EXPECT_EQ(kBodyPoseOffset + 3 * 21, kJawOffset);
  EXPECT_EQ(kJawOffset, 3 * kJawJoint);
  EXPECT_EQ(kLeftEyeOffset, 3 * kLeftEyeJoint);
  EXPECT_EQ(kRightEyeOffset, 3 * kRightEyeJoint);
  EXPECT_EQ(kLeftHandOffset, 3 * 25);
  EXPECT_EQ(kRightHandOffset, kLeftHandOffset + 45);
  EXPECT_EQ(kRightHandOffset + 45, kPoseDims);
}

TEST(SmplxLayoutTest, PartsCoverEveryJointButTheEyesExactlyOnce) {
  std::multiset<int> covered;
  for (BodyPart part : kAllBodyParts) {
    for (int joint : PartJoints(part)) covered.insert(joint);
  }
  EXPECT_EQ(covered.size(), 53u);
  for (int j = 0; j < kNumJoints; ++j) {
    const size_t expected = (j == kLeftEyeJoint || j == kRightEyeJoint) ? 0 : 1;
    EXPECT_EQ(covered.count(j), expected) << JointName(j);
  }
  EXPECT_THAT(PartJoints(BodyPart::kUpper), ::testing::ElementsAre(3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21));
  EXPECT_THAT(PartJoints(BodyPart::kLower), ::testing::ElementsAre(0, 1, 2, 4, 5, 7, 8, 10, 11));
  EXPECT_THAT(PartJoints(BodyPart::kFace), ::testing::ElementsAre(22));
  EXPECT_EQ(PartJoints(BodyPart::kHands).size(), 30u);
  EXPECT_EQ(PartJoints(BodyPart::kHands).front(), 25);
}

TEST(SmplxLayoutTest, PartsTileThe421FeatureVector) {
  EXPECT_EQ(PartDims(BodyPart::kUpper), 78);
  EXPECT_EQ(PartDims(BodyPart::kHands), 180);
  EXPECT_EQ(PartDims(BodyPart::kLower), 57);
  EXPECT_EQ(PartDims(BodyPart::kFace), 106);
  int offset = 0;
  for (BodyPart part : kAllBodyParts) {
    EXPECT_EQ(PartOffset(part), offset) << BodyPartName(part);
    offset += PartDims(part);
  }
  EXPECT_EQ(offset, kFrameFeatureDims);
  EXPECT_EQ(kFrameFeatureDims, 421);
  EXPECT_EQ(kTranslationFeatureOffset, PartOffset(BodyPart::kLower) + 54);
  EXPECT_EQ(kExpressionFeatureOffset + kNumExpressions, kFrameFeatureDims);
  EXPECT_STREQ(BodyPartName(BodyPart::kHands), "hands");
}

TEST(SmplxLayoutTest, JointFeatureOffsetsFollowPartOrder) {
  std::set<int> offsets;
  for (BodyPart part : kAllBodyParts) {
    const auto joints = PartJoints(part);
    for (size_t k = 0; k < joints.size(); ++k) {
      EXPECT_EQ(JointFeatureOffset(joints[k]), PartOffset(part) + 6 * static_cast<int>(k));
      offsets.insert(JointFeatureOffset(joints[k]));
    }
  }
  EXPECT_EQ(offsets.size(), 53u);
  EXPECT_EQ(JointFeatureOffset(kLeftEyeJoint), -1);
  EXPECT_EQ(JointFeatureOffset(kRightEyeJoint), -1);
  EXPECT_EQ(JointFeatureOffset(kJawJoint), kJawFeatureOffset);
  EXPECT_EQ(JointFeatureOffset(99), -1);
}

// The layout is usable at compile time (e.g. for array sizes in the engine).
static_assert(PartDims(BodyPart::kLower) == 57);
static_assert(PartOffset(BodyPart::kFace) == 315);
static_assert(JointParent(22) == 15);
static_assert(JointFeatureOffset(0) == kLowerOffset);
static_assert(PartJoints(BodyPart::kUpper).size() == 13);

}  // namespace
}  // namespace persona::motion
