#include "core/motion/motion_clip.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "core/util/npy.h"
#include "tests/core/numpy_runner.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::motion {
namespace {

using ::persona::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

MotionClip SmallClip(int frames) {
  MotionClip clip = ZeroMotionClip(frames);
  for (size_t i = 0; i < clip.poses.size(); ++i) clip.poses[i] = 0.001f * static_cast<float>(i % 997);
  for (size_t i = 0; i < clip.expressions.size(); ++i) clip.expressions[i] = -0.5f + 0.01f * (i % 101);
  for (size_t i = 0; i < clip.trans.size(); ++i) clip.trans[i] = 0.1 * i + 1.0 / 3.0;
  for (size_t i = 0; i < clip.betas.size(); ++i) clip.betas[i] = 0.002f * i;
  return clip;
}

TEST(MotionClipTest, ReadsTheRealBeat2Fixture) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_1_1.npz");
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip clip, ReadBeat2Npz(path));
  EXPECT_EQ(clip.num_frames, 1906);
  EXPECT_EQ(clip.poses.size(), 1906u * kPoseDims);
  EXPECT_EQ(clip.expressions.size(), 1906u * kNumExpressions);
  EXPECT_EQ(clip.trans.size(), 1906u * 3);
  EXPECT_EQ(clip.betas.size(), static_cast<size_t>(kNumBetas));
  EXPECT_EQ(clip.model, "smplx2020");
  EXPECT_EQ(clip.gender, "neutral");
  EXPECT_EQ(clip.frame_rate_hz, 30);
  EXPECT_NEAR(clip.trans[0], 0.20079492, 1e-8);
  EXPECT_NEAR(clip.trans[1], 1.2881492, 1e-7);
  EXPECT_NEAR(clip.trans[2], -0.3711281, 1e-7);
}

TEST(MotionClipTest, WriteThenReadIsExact) {
  const MotionClip clip = SmallClip(7);
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, WriteBeat2NpzBytes(clip));
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip back, ReadBeat2NpzBytes(bytes, "small.npz"));
  EXPECT_EQ(back.num_frames, 7);
  EXPECT_EQ(back.poses, clip.poses);
  EXPECT_EQ(back.expressions, clip.expressions);
  EXPECT_EQ(back.trans, clip.trans);
  EXPECT_EQ(back.betas, clip.betas);
  EXPECT_EQ(back.model, clip.model);
  EXPECT_EQ(back.gender, clip.gender);
}

TEST(Beat2NpzBuilderTest, FrameByFrameGivesTheFileWriteBeat2NpzBytesWrites) {
  const MotionClip clip = SmallClip(9);
  Beat2NpzBuilder builder;
  std::vector<float> trans32(3);
  for (int t = 0; t < clip.num_frames; ++t) {
    for (int i = 0; i < 3; ++i) trans32[i] = static_cast<float>(clip.trans[t * 3 + i]);
    builder.AddFrame(clip.poses.data() + t * kPoseDims, clip.expressions.data() + t * kNumExpressions,
                     trans32.data());
  }
  EXPECT_EQ(builder.num_frames(), 9);
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents npz, builder.Finish(clip.betas));
  EXPECT_EQ(builder.num_frames(), 0) << "Finish hands the arrays over";
  EXPECT_EQ(npz["poses"].data.size() + npz["expressions"].data.size() + npz["trans"].data.size(),
            static_cast<size_t>(9 * Beat2NpzBuilder::kBytesPerFrame));
  std::string bytes;
  PERSONA_ASSERT_OK(WriteNpzChunks(npz, 1000, [&](absl::string_view chunk) {
    bytes.append(chunk.data(), chunk.size());
    return true;
  }));
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip back, ReadBeat2NpzBytes(bytes, "built.npz"));
  EXPECT_EQ(back.num_frames, 9);
  EXPECT_EQ(back.poses, clip.poses);
  EXPECT_EQ(back.expressions, clip.expressions);
  EXPECT_EQ(back.betas, clip.betas);
  for (size_t i = 0; i < clip.trans.size(); ++i) {
    EXPECT_EQ(back.trans[i], static_cast<double>(static_cast<float>(clip.trans[i]))) << "float translation, widened";
  }
  // The same keys and dtypes as the whole-clip writer.
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents whole, ReadNpzBytes(*WriteBeat2NpzBytes(clip), "whole.npz"));
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents built, ReadNpzBytes(bytes, "built.npz"));
  ASSERT_EQ(built.size(), whole.size());
  for (const auto& [key, array] : whole) {
    ASSERT_TRUE(built.count(key)) << key;
    EXPECT_EQ(built[key].DtypeString(), array.DtypeString()) << key;
    EXPECT_EQ(built[key].shape, array.shape) << key;
  }
}

TEST(Beat2NpzBuilderTest, RefusesNonFiniteFrames) {
  Beat2NpzBuilder builder;
  std::vector<float> poses(kPoseDims, 0.0f), expressions(kNumExpressions, 0.0f), trans(3, 0.0f);
  expressions[4] = std::nanf("");
  builder.AddFrame(poses.data(), expressions.data(), trans.data());
  EXPECT_THAT(builder.Finish({}).status(), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("NaN")));
}

TEST(MotionClipTest, UntrustedFilesAreBoundedByFrameCount) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, WriteBeat2NpzBytes(SmallClip(2000)));
  EXPECT_THAT(ReadBeat2NpzBytes(bytes, "style.npz", Beat2NpzLimitsForFrames(100)),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("style.npz: its arrays declare"), HasSubstr("allowed here"))));
  PERSONA_ASSERT_OK_AND_ASSIGN(MotionClip clip, ReadBeat2NpzBytes(bytes, "style.npz", Beat2NpzLimitsForFrames(2000)));
  EXPECT_EQ(clip.num_frames, 2000);
}

TEST(MotionClipTest, WritesBeat2KeysAndDtypes) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, WriteBeat2NpzBytes(SmallClip(4)));
  PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents npz, ReadNpzBytes(bytes, "x.npz"));
  EXPECT_EQ(npz["poses"].DtypeString(), "<f4");
  EXPECT_EQ(npz["expressions"].DtypeString(), "<f8");
  EXPECT_EQ(npz["trans"].DtypeString(), "<f8");
  EXPECT_EQ(npz["betas"].DtypeString(), "<f4");
  EXPECT_EQ(npz["model"].DtypeString(), "<U9");
  EXPECT_EQ(npz["gender"].DtypeString(), "<U7");
  EXPECT_EQ(npz["mocap_frame_rate"].DtypeString(), "<i4");
  EXPECT_TRUE(npz["mocap_frame_rate"].shape.empty());
}

TEST(MotionClipTest, NpzWeWriteLoadsInNumpyWithBeat2Layout) {
  PERSONA_REQUIRE_NUMPY();
  const std::string path = persona::testing::MakeTempDir("motion_numpy") + "/clip.npz";
  PERSONA_ASSERT_OK(WriteBeat2Npz(path, SmallClip(5)));
  const auto result = persona::testing::RunNumpy(
      "import sys, numpy as np\n"
      "d = np.load(sys.argv[1])\n"
      "for k in sorted(d.files): print(k, d[k].dtype.str, d[k].shape)\n"
      "print(str(d['model']), str(d['gender']), int(d['mocap_frame_rate']))\n"
      "print(round(float(d['trans'][4, 2]), 12))\n",
      {path});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  EXPECT_EQ(result.stdout_text,
            "betas <f4 (300,)\n"
            "expressions <f8 (5, 100)\n"
            "gender <U7 ()\n"
            "mocap_frame_rate <i4 ()\n"
            "model <U9 ()\n"
            "poses <f4 (5, 165)\n"
            "trans <f8 (5, 3)\n"
            "smplx2020 neutral 30\n"
            "1.733333333333\n");
}

NpzContents ContentsOf(const MotionClip& clip) {
  absl::StatusOr<std::string> bytes = WriteBeat2NpzBytes(clip);
  EXPECT_TRUE(bytes.ok());
  absl::StatusOr<NpzContents> npz = ReadNpzBytes(*bytes, "x");
  EXPECT_TRUE(npz.ok());
  return *npz;
}

absl::StatusOr<MotionClip> ReadContents(const NpzContents& npz) {
  absl::StatusOr<std::string> bytes = WriteNpzBytes(npz);
  if (!bytes.ok()) return bytes.status();
  return ReadBeat2NpzBytes(*bytes, "2_scott.npz");
}

TEST(MotionClipTest, WrongShapesAndDtypesNameTheFileAndKey) {
  NpzContents npz = ContentsOf(SmallClip(3));
  npz["poses"] = NpyArray::FromFloats({10, 3}, std::vector<float>(30));
  EXPECT_THAT(ReadContents(npz), StatusIs(absl::StatusCode::kInvalidArgument,
                                          HasSubstr("2_scott.npz: 'poses' has shape (10, 3), expected (T,165)")));

  npz = ContentsOf(SmallClip(3));
  npz["expressions"] = NpyArray::FromDoubles({4, 100}, std::vector<double>(400));
  EXPECT_THAT(ReadContents(npz), StatusIs(absl::StatusCode::kInvalidArgument,
                                          HasSubstr("'expressions' has shape (4, 100), expected (T,100) with T=3")));

  npz = ContentsOf(SmallClip(3));
  npz["trans"] = NpyArray::FromString("nope");
  EXPECT_THAT(ReadContents(npz), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'trans' has shape ()")));

  npz = ContentsOf(SmallClip(3));
  NpyArray bytes_poses;
  bytes_poses.dtype = NpyDtype::kUint8;
  bytes_poses.shape = {3, kPoseDims};
  bytes_poses.data.assign(3 * kPoseDims, '\0');
  npz["poses"] = bytes_poses;
  EXPECT_THAT(ReadContents(npz),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'poses' has dtype |u1, expected a float array")));

  npz = ContentsOf(SmallClip(3));
  npz["trans"] = NpyArray::FromInt32({3, 3}, std::vector<int32_t>(9, 1));
  EXPECT_THAT(ReadContents(npz),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'trans' has dtype <i4, expected a float array")));

  npz = ContentsOf(SmallClip(3));
  npz["betas"] = NpyArray::FromFloats({2, 10}, std::vector<float>(20));
  EXPECT_THAT(ReadContents(npz), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'betas' has shape (2, 10)")));

  npz = ContentsOf(SmallClip(3));
  npz["model"] = NpyArray::FromFloats({1}, std::vector<float>{1});
  EXPECT_THAT(ReadContents(npz), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'model'")));

  npz = ContentsOf(SmallClip(3));
  npz["mocap_frame_rate"] = NpyArray::FromDoubles({}, std::vector<double>{-30});
  EXPECT_THAT(ReadContents(npz), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'mocap_frame_rate'")));

  npz = ContentsOf(SmallClip(3));
  npz.erase("poses");
  EXPECT_THAT(ReadContents(npz), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no 'poses' array")));
}

TEST(MotionClipTest, NanAndInfAreRejectedWithTheirPosition) {
  MotionClip clip = SmallClip(3);
  NpzContents npz = ContentsOf(clip);
  std::vector<double> trans = clip.trans;
  trans[3 * 2 + 1] = NAN;
  npz["trans"] = NpyArray::FromDoubles({3, 3}, trans);
  EXPECT_THAT(ReadContents(npz),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'trans' holds nan at frame 2, dim 1")));
  clip.poses[kPoseDims + 5] = INFINITY;
  EXPECT_THAT(WriteBeat2NpzBytes(clip),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'poses' holds inf at frame 1, dim 5")));
}

TEST(MotionClipTest, MissingOptionalKeysBecomeZerosWithAWarning) {
  NpzContents npz = ContentsOf(SmallClip(3));
  npz.erase("expressions");
  npz.erase("trans");
  npz.erase("model");
  ::testing::internal::CaptureStderr();
  absl::StatusOr<MotionClip> clip = ReadContents(npz);
  const std::string log = ::testing::internal::GetCapturedStderr();
  PERSONA_ASSERT_OK(clip.status());
  EXPECT_EQ(clip->expressions, std::vector<float>(300, 0.0f));
  EXPECT_EQ(clip->trans, std::vector<double>(9, 0.0));
  EXPECT_EQ(clip->model, "smplx2020");
  EXPECT_THAT(log, AllOf(HasSubstr("no 'expressions'"), HasSubstr("no 'trans'"), HasSubstr("2_scott.npz")));
}

TEST(MotionClipTest, TruncatedAndMissingFilesFailCleanly) {
  PERSONA_REQUIRE_FIXTURE(path, "2_scott_0_1_1.npz");
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string bytes, ReadFileToString(path));
  for (size_t keep : {bytes.size() / 3, bytes.size() - 100}) {
    EXPECT_THAT(ReadBeat2NpzBytes(bytes.substr(0, keep), "2_scott_0_1_1.npz"),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("2_scott_0_1_1.npz")));
  }
  EXPECT_THAT(ReadBeat2Npz("/nonexistent/clip.npz"), StatusIs(absl::StatusCode::kNotFound));
}

TEST(MotionClipTest, ValidateChecksEveryArray) {
  MotionClip clip = SmallClip(2);
  PERSONA_EXPECT_OK(clip.Validate("c"));
  clip.expressions.pop_back();
  EXPECT_THAT(clip.Validate("c"), StatusIs(absl::StatusCode::kInvalidArgument,
                                           HasSubstr("c: 'expressions' has 199 values, expected 200")));
  clip = SmallClip(2);
  clip.betas.resize(301);
  EXPECT_THAT(clip.Validate("c"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'betas'")));
  clip = SmallClip(2);
  clip.frame_rate_hz = 0;
  EXPECT_THAT(clip.Validate("c"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("frame rate")));
  PERSONA_EXPECT_OK(ZeroMotionClip(0).Validate("empty"));
}

TEST(MotionClipTest, SliceKeepsTheFrameRangeAndMetadata) {
  const MotionClip clip = SmallClip(10);
  const MotionClip slice = SliceMotionClip(clip, 3, 7);
  EXPECT_EQ(slice.num_frames, 4);
  PERSONA_EXPECT_OK(slice.Validate("slice"));
  EXPECT_EQ(slice.poses[0], clip.poses[3 * kPoseDims]);
  EXPECT_EQ(slice.trans.back(), clip.trans[7 * 3 - 1]);
  EXPECT_EQ(slice.betas, clip.betas);
  EXPECT_EQ(SliceMotionClip(clip, 8, 100).num_frames, 2);
  EXPECT_EQ(SliceMotionClip(clip, 5, 2).num_frames, 0);
}

}  // namespace
}  // namespace persona::motion
