#include "core/motion/bvh_export.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "core/data/bvh.h"
#include "core/motion/rotation.h"
#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "tests/core/motion/export_test_clips.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::motion {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The rotation a BVH joint's channels describe, composed the way BVH
// readers do (each rotation channel right-multiplied in file order),
// independently of the writer's Euler decomposition.
void ChannelRotation(const data::BvhMotion& bvh, const data::BvhJoint& joint, int frame, double* matrix) {
  double r[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  for (size_t c = 0; c < joint.channels.size(); ++c) {
    const data::BvhChannel channel = joint.channels[c];
    int axis;
    if (channel == data::BvhChannel::kXrotation) {
      axis = 0;
    } else if (channel == data::BvhChannel::kYrotation) {
      axis = 1;
    } else if (channel == data::BvhChannel::kZrotation) {
      axis = 2;
    } else {
      continue;
    }
    const double degrees =
        bvh.values[static_cast<size_t>(frame) * bvh.channels_per_frame + joint.first_channel + c];
    double axis_angle[3] = {0, 0, 0};
    axis_angle[axis] = degrees * kPi / 180.0;
    double elementary[9], product[9];
    AxisAngleToMatrix(axis_angle, elementary);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        product[3 * i + j] =
            r[3 * i] * elementary[j] + r[3 * i + 1] * elementary[3 + j] + r[3 * i + 2] * elementary[6 + j];
      }
    }
    std::copy(product, product + 9, r);
  }
  std::copy(r, r + 9, matrix);
}

double PositionChannel(const data::BvhMotion& bvh, const data::BvhJoint& joint, int frame, data::BvhChannel which) {
  for (size_t c = 0; c < joint.channels.size(); ++c) {
    if (joint.channels[c] == which) {
      return bvh.values[static_cast<size_t>(frame) * bvh.channels_per_frame + joint.first_channel + c];
    }
  }
  return NAN;
}

// Every joint's rotation, offset and the root's position agree with the clip.
void ExpectBvhMatchesClip(const data::BvhMotion& bvh, const MotionClip& clip) {
  ASSERT_EQ(bvh.joints.size(), static_cast<size_t>(kNumJoints));
  ASSERT_EQ(bvh.num_frames, clip.num_frames);
  EXPECT_NEAR(bvh.frame_time_seconds, 1.0 / clip.frame_rate_hz, 1e-7);
  const SmplxSkeleton& skeleton = SmplxSkeleton::Default();
  std::vector<int> smplx_of(bvh.joints.size(), -1);
  for (size_t b = 0; b < bvh.joints.size(); ++b) {
    for (int joint = 0; joint < kNumJoints; ++joint) {
      if (bvh.joints[b].name == JointName(joint)) smplx_of[b] = joint;
    }
    ASSERT_GE(smplx_of[b], 0) << bvh.joints[b].name << " is not an SMPL-X joint";
    const int parent = bvh.joints[b].parent;
    EXPECT_EQ(parent < 0 ? -1 : smplx_of[parent], JointParent(smplx_of[b])) << bvh.joints[b].name;
    for (int k = 0; k < 3; ++k) {
      const double expected = parent < 0 ? 0.0 : 100.0 * skeleton.offsets()[3 * smplx_of[b] + k];
      EXPECT_NEAR(bvh.joints[b].offset[k], expected, 1e-4) << bvh.joints[b].name << " offset (cm)";
    }
  }
  double worst_rad = 0, worst_cm = 0;
  for (int t = 0; t < clip.num_frames; ++t) {
    for (size_t b = 0; b < bvh.joints.size(); ++b) {
      const float* pose = &clip.poses[static_cast<size_t>(t) * kPoseDims + 3 * smplx_of[b]];
      const double axis_angle[3] = {pose[0], pose[1], pose[2]};
      double expected[9], actual[9];
      AxisAngleToMatrix(axis_angle, expected);
      ChannelRotation(bvh, bvh.joints[b], t, actual);
      worst_rad = std::max(worst_rad, RotationAngleBetween(expected, actual));
    }
    const data::BvhJoint& root = bvh.joints[0];
    const data::BvhChannel axes[3] = {data::BvhChannel::kXposition, data::BvhChannel::kYposition,
                                      data::BvhChannel::kZposition};
    for (int k = 0; k < 3; ++k) {
      // The root channels are the pelvis's world position.
      const double expected = 100.0 * (skeleton.rest_joints()[k] + clip.trans[3 * t + k]);
      worst_cm = std::max(worst_cm, std::abs(PositionChannel(bvh, root, t, axes[k]) - expected));
    }
  }
  EXPECT_LT(worst_rad, 1e-4) << "largest joint rotation error";
  EXPECT_LT(worst_cm, 1e-3) << "largest root position error (cm)";
}

TEST(BvhExportTest, RandomPosesRoundTripThroughAnIndependentParser) {
  const MotionClip clip = testing::RandomPoseClip(/*frames=*/60, /*seed=*/3);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string text, MotionClipToBvh(clip));
  PERSONA_ASSERT_OK_AND_ASSIGN(data::BvhMotion bvh, data::ParseBvh(text, "export.bvh"));
  ExpectBvhMatchesClip(bvh, clip);
}

TEST(BvhExportTest, GimbalLockedAndHalfTurnRotationsRoundTrip) {
  MotionClip clip = ZeroMotionClip(4);
  // A 90 degree turn about y (the middle Euler axis) and turns of pi.
  const float cases[4][3] = {{0, 1.5707963f, 0}, {0.3f, -1.5707963f, 0.2f}, {3.1415926f, 0, 0}, {0, 0, -3.1415926f}};
  for (int t = 0; t < 4; ++t) {
    for (int joint = 0; joint < kNumJoints; ++joint) std::copy_n(cases[t], 3, &clip.poses[t * kPoseDims + 3 * joint]);
  }
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string text, MotionClipToBvh(clip));
  PERSONA_ASSERT_OK_AND_ASSIGN(data::BvhMotion bvh, data::ParseBvh(text, "gimbal.bvh"));
  ExpectBvhMatchesClip(bvh, clip);
}

TEST(BvhExportTest, AJointTurningSteadilyNeverJumpsAWholeTurn) {
  // The right wrist turns two full turns about z in 120 frames: 6 degrees a
  // frame. Wrapped Euler angles would jump by 360 somewhere; players that
  // interpolate channels would spin the hand the long way round.
  MotionClip clip = ZeroMotionClip(120);
  for (int t = 0; t < clip.num_frames; ++t) {
    const double angle = std::remainder(4.0 * kPi * t / clip.num_frames, 2.0 * kPi);
    clip.poses[t * kPoseDims + 3 * 21 + 2] = static_cast<float>(angle);
  }
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string text, MotionClipToBvh(clip));
  PERSONA_ASSERT_OK_AND_ASSIGN(data::BvhMotion bvh, data::ParseBvh(text, "spin.bvh"));
  ExpectBvhMatchesClip(bvh, clip);
  double largest_step = 0;
  for (int t = 1; t < bvh.num_frames; ++t) {
    for (int c = 0; c < bvh.channels_per_frame; ++c) {
      largest_step = std::max<double>(largest_step, std::abs(bvh.values[t * bvh.channels_per_frame + c] -
                                                     bvh.values[(t - 1) * bvh.channels_per_frame + c]));
    }
  }
  EXPECT_LT(largest_step, 10.0) << "degrees between neighbouring frames";
}

TEST(BvhExportTest, RealCaptureRoundTrips) {
  PERSONA_REQUIRE_FIXTURE(npz, "2_scott_0_1_1.npz");
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip full, ReadBeat2Npz(npz));
  const MotionClip clip = SliceMotionClip(full, 0, 300);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string text, MotionClipToBvh(clip));
  PERSONA_ASSERT_OK_AND_ASSIGN(data::BvhMotion bvh, data::ParseBvh(text, "scott.bvh"));
  ExpectBvhMatchesClip(bvh, clip);
}

TEST(BvhExportTest, AssimpReadsTheFile) {
  if (!testing::HaveAssimp()) GTEST_SKIP() << "assimp (Debian assimp-utils) is not installed";
  const std::string path = testing::MakeTempDir("bvh_assimp") + "/clip.bvh";
  PERSONA_ASSERT_OK(WriteBvh(path, testing::RandomPoseClip(30, 5)));
  const testing::CommandResult info = testing::RunCommand({testing::kAssimp, "info", path}, absl::Seconds(60));
  ASSERT_EQ(info.exit_code, 0) << info.stdout_text;
  // One animation over the 55 joints, and no end site mistaken for a joint.
  EXPECT_NE(info.stdout_text.find("Animations:         1"), std::string::npos) << info.stdout_text;
  EXPECT_NE(info.stdout_text.find("right_thumb3"), std::string::npos) << info.stdout_text;
}

TEST(BvhExportTest, AnInvalidClipIsRefusedWithItsFault) {
  MotionClip clip = ZeroMotionClip(3);
  clip.poses[7] = NAN;
  const absl::StatusOr<std::string> text = MotionClipToBvh(clip);
  ASSERT_FALSE(text.ok());
  EXPECT_EQ(text.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(text.status().message().find("poses"), std::string::npos) << text.status();
}

}  // namespace
}  // namespace persona::motion
