#include "core/data/synthetic_dataset.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>

#include "core/audio/features.h"
#include "core/data/textgrid.h"
#include "core/motion/motion_clip.h"
#include "core/motion/skeleton.h"
#include "core/util/file_io.h"
#include "core/util/npy.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::data {
namespace {

using ::persona::testing::StatusIs;

double Correlation(const std::vector<double>& a, const std::vector<double>& b) {
  const double mean_a = std::accumulate(a.begin(), a.end(), 0.0) / a.size();
  const double mean_b = std::accumulate(b.begin(), b.end(), 0.0) / b.size();
  double ab = 0, aa = 0, bb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    ab += (a[i] - mean_a) * (b[i] - mean_b);
    aa += (a[i] - mean_a) * (a[i] - mean_a);
    bb += (b[i] - mean_b) * (b[i] - mean_b);
  }
  return ab / std::sqrt(aa * bb);
}

// Per-frame speed (m/frame) of the faster wrist.
std::vector<double> WristSpeed(const motion::MotionClip& clip) {
  const std::vector<float> joints = motion::SmplxSkeleton::Default().ForwardKinematics(clip);
  std::vector<double> speed(clip.num_frames, 0.0);
  for (int t = 1; t < clip.num_frames; ++t) {
    for (int wrist : {20, 21}) {
      double d2 = 0;
      for (int k = 0; k < 3; ++k) {
        const double d = joints[(t * motion::kNumJoints + wrist) * 3 + k] - joints[((t - 1) * motion::kNumJoints + wrist) * 3 + k];
        d2 += d * d;
      }
      speed[t] = std::max(speed[t], std::sqrt(d2));
    }
  }
  return speed;
}

class SyntheticDatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = persona::testing::MakeTempDir("synthetic");
    PERSONA_ASSERT_OK(WriteSyntheticBeat2Dataset(root_, options_, &clips_));
  }
  std::string root_;
  SyntheticDatasetOptions options_;
  std::vector<SyntheticClipInfo> clips_;
};

TEST_F(SyntheticDatasetTest, WritesTheBeat2Layout) {
  ASSERT_EQ(clips_.size(), 12u);
  for (const char* sub : {"smplxflame_30", "wave16k", "textgrid", "sem"}) {
    EXPECT_TRUE(std::filesystem::is_directory(root_ + "/" + sub)) << sub;
  }
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string split, ReadFileToString(root_ + "/train_test_split.csv"));
  EXPECT_EQ(split.substr(0, 8), "id,type\n");
  EXPECT_EQ(clips_[0].id, "1_wayne_0_1_1");
  EXPECT_EQ(clips_[0].split, "test");
  EXPECT_EQ(clips_[1].split, "val");
  EXPECT_EQ(clips_[2].split, "train");
  for (const SyntheticClipInfo& clip : clips_) {
    SCOPED_TRACE(clip.id);
    EXPECT_NE(split.find(clip.id + "," + clip.split + "\n"), std::string::npos);
    PERSONA_ASSERT_OK_AND_ASSIGN(NpzContents npz, ReadNpzFile(root_ + "/smplxflame_30/" + clip.id + ".npz"));
    EXPECT_EQ(npz["poses"].DtypeString(), "<f4");
    EXPECT_EQ(npz["poses"].shape, (std::vector<int64_t>{240, 165}));
    EXPECT_EQ(npz["expressions"].DtypeString(), "<f8");
    PERSONA_ASSERT_OK_AND_ASSIGN(audio::AudioBuffer audio, audio::ReadAudioFile(root_ + "/wave16k/" + clip.id + ".wav"));
    EXPECT_EQ(audio.sample_rate_hz, 16000);
    EXPECT_EQ(audio::NumMotionFrames(audio.num_frames()), 240);
    PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid grid, ReadTextGridFile(root_ + "/textgrid/" + clip.id + ".TextGrid"));
    ASSERT_NE(grid.FindTier("words"), nullptr);
    ASSERT_NE(grid.FindTier("phones"), nullptr);
    EXPECT_GT(clip.word_onsets_s.size(), 10u);
    // The words tier marks exactly the spoken words.
    int spoken = 0;
    for (const TextGridInterval& interval : grid.FindTier("words")->intervals) spoken += !interval.text.empty();
    EXPECT_EQ(spoken, static_cast<int>(clip.word_onsets_s.size()));
  }
}

TEST_F(SyntheticDatasetTest, AudioOnsetsLineUpWithArmStrokes) {
  for (const SyntheticClipInfo& clip : clips_) {
    SCOPED_TRACE(clip.id);
    PERSONA_ASSERT_OK_AND_ASSIGN(motion::MotionClip motion, motion::ReadBeat2Npz(root_ + "/smplxflame_30/" + clip.id + ".npz"));
    PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<float> samples, audio::LoadMono16k(root_ + "/wave16k/" + clip.id + ".wav"));
    PERSONA_ASSERT_OK_AND_ASSIGN(audio::FrameFeatures features, audio::ComputeFeatures(samples));
    const std::vector<double> speed = WristSpeed(motion);
    // Onset strength smoothed over +-3 frames, against wrist speed.
    std::vector<double> onset(motion.num_frames, 0.0);
    for (int t = 0; t < motion.num_frames; ++t) {
      for (int d = -3; d <= 3; ++d) {
        const int s = std::clamp(t + d, 0, motion.num_frames - 1);
        onset[t] += features.Frame(s)[audio::kOnsetFeature];
      }
    }
    // Strokes peak 80 ms after the onsets: take the best lag up to 4 frames,
    // against the same signal circularly shifted by half the clip.
    auto lagged = [&](int lag) {
      std::vector<double> out(speed.size());
      for (size_t i = 0; i < out.size(); ++i) out[i] = speed[(i + lag) % out.size()];
      return Correlation(onset, out);
    };
    double aligned = -1;
    for (int lag = 0; lag <= 4; ++lag) aligned = std::max(aligned, lagged(lag));
    EXPECT_GT(aligned, 0.4);
    EXPECT_GT(aligned, lagged(motion.num_frames / 2) + 0.3);
  }
}

TEST_F(SyntheticDatasetTest, SpeakersHaveDistinctStyles) {
  std::vector<double> mean_speed(4, 0.0);
  std::vector<int> count(4, 0);
  for (const SyntheticClipInfo& clip : clips_) {
    PERSONA_ASSERT_OK_AND_ASSIGN(motion::MotionClip motion, motion::ReadBeat2Npz(root_ + "/smplxflame_30/" + clip.id + ".npz"));
    const std::vector<double> speed = WristSpeed(motion);
    mean_speed[clip.speaker_id] += std::accumulate(speed.begin(), speed.end(), 0.0) / speed.size();
    ++count[clip.speaker_id];
  }
  for (int s = 1; s <= 3; ++s) mean_speed[s] /= count[s];
  EXPECT_GT(mean_speed[3], 1.5 * mean_speed[1]) << "speaker 3 gestures larger than speaker 1";
  EXPECT_GT(mean_speed[2], 1.15 * mean_speed[1]);
}

TEST_F(SyntheticDatasetTest, IsDeterministicPerSeed) {
  const std::string again = persona::testing::MakeTempDir("synthetic_again");
  PERSONA_ASSERT_OK(WriteSyntheticBeat2Dataset(again, options_));
  const std::string id = clips_[3].id;
  for (const std::string& file : {"/smplxflame_30/" + id + ".npz", "/wave16k/" + id + ".wav", "/sem/" + id + ".txt"}) {
    PERSONA_ASSERT_OK_AND_ASSIGN(std::string a, ReadFileToString(root_ + file));
    PERSONA_ASSERT_OK_AND_ASSIGN(std::string b, ReadFileToString(again + file));
    EXPECT_EQ(a, b) << file;
  }
  SyntheticDatasetOptions other = options_;
  other.seed = 2;
  const std::string different = persona::testing::MakeTempDir("synthetic_seed2");
  PERSONA_ASSERT_OK(WriteSyntheticBeat2Dataset(different, other));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string a, ReadFileToString(root_ + "/wave16k/" + id + ".wav"));
  PERSONA_ASSERT_OK_AND_ASSIGN(std::string c, ReadFileToString(different + "/wave16k/" + id + ".wav"));
  EXPECT_NE(a, c);
}

TEST(SyntheticDatasetOptionsTest, RejectsOutOfRangeOptions) {
  SyntheticDatasetOptions options;
  options.num_speakers = 0;
  EXPECT_THAT(WriteSyntheticBeat2Dataset(persona::testing::MakeTempDir("synthetic_bad"), options),
              StatusIs(absl::StatusCode::kInvalidArgument));
  options = {};
  options.clip_seconds = 0.1;
  EXPECT_THAT(WriteSyntheticBeat2Dataset(persona::testing::MakeTempDir("synthetic_bad2"), options),
              StatusIs(absl::StatusCode::kInvalidArgument));
}

}  // namespace
}  // namespace persona::data
