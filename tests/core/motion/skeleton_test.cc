#include "core/motion/skeleton.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::motion {
namespace {

double Distance(const float* a, const float* b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}

TEST(SkeletonTest, RestPoseGivesRestJointsPlusTranslation) {
  const SmplxSkeleton& skeleton = SmplxSkeleton::Default();
  const std::vector<float> poses(kPoseDims, 0.0f);
  const double trans[3] = {0.5, 1.0, -0.25};
  float joints[kNumJoints * 3];
  skeleton.ForwardKinematics(poses.data(), trans, joints);
  for (int j = 0; j < kNumJoints; ++j) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(joints[3 * j + k], skeleton.rest_joints()[3 * j + k] + trans[k], 1e-6) << JointName(j);
    }
  }
}

TEST(SkeletonTest, ApproximateSkeletonHasAdultProportionsAndIsSymmetric) {
  const auto& rest = SmplxSkeleton::Default().rest_joints();
  auto y = [&](int j) { return rest[3 * j + 1]; };
  EXPECT_GT(y(15) - y(10), 1.3);  // Head above the feet: 1.3-1.7 m.
  EXPECT_LT(y(15) - y(10), 1.7);
  EXPECT_GT(rest[3 * 20] - rest[3 * 21], 1.2);  // Wrist to wrist in the T-pose.
  for (int left : {1, 4, 7, 10, 13, 16, 18, 20}) {
    const int right = left + 1;
    EXPECT_FLOAT_EQ(rest[3 * left], -rest[3 * right]) << JointName(left);
    EXPECT_FLOAT_EQ(rest[3 * left + 1], rest[3 * right + 1]);
  }
  for (int j = 25; j < 40; ++j) EXPECT_FLOAT_EQ(rest[3 * j], -rest[3 * (j + 15)]) << JointName(j);
  for (int j = 1; j < kNumJoints; ++j) {
    const float* offset = &SmplxSkeleton::Default().offsets()[3 * j];
    const double length = std::sqrt(offset[0] * offset[0] + offset[1] * offset[1] + offset[2] * offset[2]);
    EXPECT_GT(length, 0.01) << JointName(j);
    EXPECT_LT(length, 0.45) << JointName(j);
  }
}

TEST(SkeletonTest, BonesKeepTheirLengthsUnderAnyPose) {
  const SmplxSkeleton& skeleton = SmplxSkeleton::Default();
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> angle(-1.5f, 1.5f);
  const double trans[3] = {0, 0, 0};
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<float> poses(kPoseDims);
    for (float& v : poses) v = angle(rng);
    float joints[kNumJoints * 3];
    skeleton.ForwardKinematics(poses.data(), trans, joints);
    for (int j = 1; j < kNumJoints; ++j) {
      const float* offset = &skeleton.offsets()[3 * j];
      const double length = std::sqrt(offset[0] * offset[0] + offset[1] * offset[1] + offset[2] * offset[2]);
      EXPECT_NEAR(Distance(&joints[3 * j], &joints[3 * JointParent(j)]), length, 1e-5) << JointName(j);
    }
  }
}

TEST(SkeletonTest, ARotationMovesOnlyItsDescendants) {
  const SmplxSkeleton& skeleton = SmplxSkeleton::Default();
  std::vector<float> poses(kPoseDims, 0.0f);
  const double trans[3] = {0, 0, 0};
  float rest[kNumJoints * 3], bent[kNumJoints * 3];
  skeleton.ForwardKinematics(poses.data(), trans, rest);
  poses[3 * 18 + 1] = -1.0f;  // Bend the left elbow.
  skeleton.ForwardKinematics(poses.data(), trans, bent);
  for (int j = 0; j < kNumJoints; ++j) {
    bool descendant = false;
    for (int a = JointParent(j); a >= 0; a = JointParent(a)) descendant |= a == 18;
    if (descendant) {
      EXPECT_GT(Distance(&rest[3 * j], &bent[3 * j]), 0.05) << JointName(j);
    } else {
      EXPECT_LT(Distance(&rest[3 * j], &bent[3 * j]), 1e-7) << JointName(j);
    }
  }
  // A quarter turn of the pelvis about y swings the left hip from +x to -z.
  std::vector<float> turned(kPoseDims, 0.0f);
  turned[1] = 1.5707963267948966f;
  float joints[kNumJoints * 3];
  skeleton.ForwardKinematics(turned.data(), trans, joints);
  const auto& rest_joints = skeleton.rest_joints();
  const double dx = rest_joints[3] - rest_joints[0], dz = rest_joints[5] - rest_joints[2];
  EXPECT_NEAR(joints[3] - joints[0], dz, 1e-6);
  EXPECT_NEAR(joints[5] - joints[2], -dx, 1e-6);
}

TEST(SkeletonTest, RealClipStandsOnTheFloor) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_1_1.npz");
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip clip, ReadBeat2Npz(path));
  const std::vector<float> joints = SmplxSkeleton::Default().ForwardKinematics(clip);
  ASSERT_EQ(joints.size(), static_cast<size_t>(clip.num_frames) * kNumJoints * 3);
  float low = 1e9f, high = -1e9f, head_low = 1e9f;
  for (int t = 0; t < clip.num_frames; ++t) {
    const float* frame = &joints[static_cast<size_t>(t) * kNumJoints * 3];
    const float foot = std::min(frame[3 * 10 + 1], frame[3 * 11 + 1]);
    low = std::min(low, foot);
    high = std::max(high, foot);
    head_low = std::min(head_low, frame[3 * 15 + 1] - foot);
  }
  // A standing speaker: the lower foot stays within a few cm of one height,
  // the head well above it.
  EXPECT_LT(high - low, 0.1f);
  EXPECT_GT(head_low, 1.2f);
}

}  // namespace
}  // namespace persona::motion
