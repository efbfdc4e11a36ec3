// The training data layer: sources and splits, speakers, normalisation
// statistics from the data, windows and token-rate labels.
#include "core/train/training_set.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/data/phonemes.h"
#include "core/data/synthetic_dataset.h"
#include "core/model/model_config.h"
#include "core/motion/motion_clip.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::train {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

class TrainingSetTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(testing::MakeTempDir("training_set") + "/beat2");
    data::SyntheticDatasetOptions options;
    options.num_speakers = 2;
    options.clips_per_speaker = 4;
    options.omit_sem_every = 2;  // Half the clips without sem labels.
    ASSERT_THAT(data::WriteSyntheticBeat2Dataset(*dir_, options), IsOk());
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static DataSource Source() {
    DataSource source;
    source.data_dir = *dir_;
    return source;
  }
  // The training split as a TrainingSet normalised by its own statistics.
  static absl::StatusOr<TrainingSet> TrainSet() {
    absl::StatusOr<data::Beat2Dataset> train = OpenDataset(Source(), false);
    if (!train.ok()) return train.status();
    absl::StatusOr<motion::Normalizer> normalizer = NormalizerFromData(*train);
    if (!normalizer.ok()) return normalizer.status();
    model::ModelConfig config = model::SmallConfig();
    config.speakers = SpeakersOf(*train);
    config.default_speaker_id = config.speakers[0].id;
    return TrainingSet::Create(*train, *normalizer, config, 20);
  }
  static std::string* dir_;
};

std::string* TrainingSetTest::dir_ = nullptr;

TEST_F(TrainingSetTest, SplitsAndSpeakersFollowTheSource) {
  absl::StatusOr<data::Beat2Dataset> train = OpenDataset(Source(), /*held_out=*/false);
  absl::StatusOr<data::Beat2Dataset> test = OpenDataset(Source(), /*held_out=*/true);
  ASSERT_THAT(train, IsOk());
  ASSERT_THAT(test, IsOk());
  EXPECT_EQ(train->clips().size(), 4u);  // Clips 2 and 3 of each speaker.
  EXPECT_EQ(test->clips().size(), 2u);   // Clip 0 of each.
  std::vector<model::SpeakerEntry> speakers = SpeakersOf(*train);
  ASSERT_EQ(speakers.size(), 2u);
  EXPECT_EQ(speakers[0].id, "1");
  EXPECT_EQ(speakers[1].id, "2");
  EXPECT_FALSE(speakers[0].name.empty());

  // With a training fraction, the held-out data is the tail of the same clips.
  DataSource split = Source();
  split.train_fraction = 0.75;
  absl::StatusOr<data::Beat2Dataset> head = OpenDataset(split, false);
  absl::StatusOr<data::Beat2Dataset> tail = OpenDataset(split, true);
  ASSERT_THAT(head, IsOk());
  ASSERT_THAT(tail, IsOk());
  ASSERT_EQ(head->clips().size(), tail->clips().size());
  EXPECT_EQ(tail->clips()[0].begin_frame, head->clips()[0].num_frames);

  // A validation split: the held-out range stops short of the clip's end,
  // so the test tail stays unseen.
  DataSource validation = split;
  validation.train_fraction = 0.5;
  validation.held_out_end_fraction = 0.75;
  absl::StatusOr<data::Beat2Dataset> middle = OpenDataset(validation, true);
  ASSERT_THAT(middle, IsOk());
  const data::Beat2Clip& band = middle->clips()[0];
  const int total = head->clips()[0].num_frames + tail->clips()[0].num_frames;
  EXPECT_EQ(band.begin_frame, std::lround(0.5 * total));
  EXPECT_EQ(band.begin_frame + band.num_frames, head->clips()[0].num_frames);
}

TEST_F(TrainingSetTest, RejectsSourcesThatNameNoDataOrHoldNothingOut) {
  DataSource none;
  EXPECT_THAT(none.Validate(), StatusIs(absl::StatusCode::kInvalidArgument));
  DataSource both = Source();
  both.motion_npz = "a.npz";
  both.audio = "a.wav";
  EXPECT_THAT(both.Validate(), StatusIs(absl::StatusCode::kInvalidArgument));
  DataSource clip;
  clip.motion_npz = "a.npz";
  clip.audio = "a.wav";
  EXPECT_THAT(clip.Validate(), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("train_fraction")));
  clip.train_fraction = 0.8;
  EXPECT_THAT(clip.Validate(), IsOk());
  clip.held_out_end_fraction = 0.8;  // Nothing left between the two.
  EXPECT_THAT(clip.Validate(), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("held-out end")));
  DataSource directory = Source();  // Unsplit: the held-out data is a split.
  directory.held_out_end_fraction = 0.8;
  EXPECT_THAT(directory.Validate(), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("split clips")));
}

TEST_F(TrainingSetTest, NormalisesWindowsAndReducesLabelsToTokens) {
  absl::StatusOr<TrainingSet> set = TrainSet();
  ASSERT_THAT(set, IsOk());
  // 8 s clips: 240 frames give windows at 0, 20, ..., 100.
  EXPECT_EQ(set->windows().size(), 4u * 6u);
  EXPECT_EQ(set->WindowsOfSpeaker(0).size(), 12u);
  EXPECT_EQ(set->coverage().num_speakers, 2);
  EXPECT_EQ(set->coverage().clips_with_phones, 4);
  EXPECT_EQ(set->coverage().clips_with_sem, 2);
  EXPECT_TRUE(set->coverage().contrastive_loss());

  // The data's own statistics normalise it to mean 0 (per dimension, all frames).
  double sum = 0;
  int64_t count = 0;
  for (const TrainingClip& clip : set->clips()) {
    for (int t = 0; t < clip.num_frames; ++t) sum += clip.features[static_cast<size_t>(t) * 421 + 80];
    count += clip.num_frames;
  }
  EXPECT_NEAR(sum / count, 0.0, 1e-3);

  int with_sem = 0, without_sem = 0;
  for (size_t w = 0; w < set->windows().size(); ++w) {
    TokenLabels labels = set->Labels(static_cast<int>(w), 5);
    ASSERT_EQ(labels.phones.size(), 32u);
    ASSERT_EQ(labels.semantic_targets.size(), 32u * 5);
    for (int64_t phone : labels.phones) EXPECT_TRUE(phone >= -1 && phone < data::kNumPhones);
    const TrainingClip& clip = set->clips()[set->windows()[w].clip];
    bool any_valid = false;
    for (int k = 0; k < 32; ++k) {
      float hot = 0;
      for (int c = 0; c < 5; ++c) hot += labels.semantic_targets[k * 5 + c];
      // A labelled token has at least one category, an unlabelled one none.
      EXPECT_EQ(hot > 0, labels.semantic_valid[k] == 1);
      any_valid = any_valid || labels.semantic_valid[k];
    }
    (clip.has_sem ? with_sem : without_sem) += 1;
    if (clip.has_sem) {
      EXPECT_TRUE(any_valid);
    } else {
      // Without sem labels every token is one motion-activity class.
      for (int k = 0; k < 32; ++k) {
        float hot = 0;
        for (int c = 0; c < 5; ++c) hot += labels.semantic_targets[k * 5 + c];
        EXPECT_EQ(hot, 1.0f);
        EXPECT_EQ(labels.semantic_valid[k], 1);
      }
    }
  }
  EXPECT_GT(with_sem, 0);
  EXPECT_GT(without_sem, 0);
}

TEST_F(TrainingSetTest, ActivityClassesAreEachSpeakersSpeedQuintiles) {
  absl::StatusOr<TrainingSet> set = TrainSet();
  ASSERT_THAT(set, IsOk());
  for (int speaker = 0; speaker < 2; ++speaker) {
    std::vector<int> counts(kActivityClasses, 0);
    int frames = 0;
    for (const TrainingClip& clip : set->clips()) {
      if (clip.speaker_index != speaker) continue;
      ASSERT_EQ(clip.activity_class.size(), static_cast<size_t>(clip.num_frames));
      for (int8_t c : clip.activity_class) ++counts[c];
      frames += clip.num_frames;
    }
    for (int c = 0; c < kActivityClasses; ++c) EXPECT_NEAR(counts[c], frames / 5.0, frames * 0.02) << speaker << " " << c;
  }
  // A class is how fast the upper body moves: compare the mean frame-to-frame
  // change of the upper body's features in the calmest and busiest classes.
  double change[2] = {0, 0};
  int count[2] = {0, 0};
  for (const TrainingClip& clip : set->clips()) {
    for (int t = 1; t < clip.num_frames; ++t) {
      const int c = clip.activity_class[t];
      if (c != 0 && c != kActivityClasses - 1) continue;
      double d = 0;
      for (int k = 0; k < 78; ++k) {
        d += std::abs(clip.features[static_cast<size_t>(t) * 421 + k] - clip.features[static_cast<size_t>(t - 1) * 421 + k]);
      }
      change[c == 0 ? 0 : 1] += d;
      count[c == 0 ? 0 : 1] += 1;
    }
  }
  EXPECT_LT(change[0] / count[0], 0.7 * change[1] / count[1]);
}

TEST_F(TrainingSetTest, UnknownSpeakersAndShortClipsAreErrors) {
  absl::StatusOr<data::Beat2Dataset> train = OpenDataset(Source(), false);
  ASSERT_THAT(train, IsOk());
  motion::Normalizer identity = motion::Normalizer::Identity();
  model::ModelConfig config = model::SmallConfig();  // Speaker "1" only.
  EXPECT_THAT(TrainingSet::Create(*train, identity, config, 20),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not one of the model's speakers")));
  config.speakers = SpeakersOf(*train);
  config.window_frames = 512;  // Longer than any clip.
  EXPECT_THAT(TrainingSet::Create(*train, identity, config, 20),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no clip")));
  absl::StatusOr<TrainingSet> evaluation = TrainingSet::CreateForEvaluation(*train, identity, config, 20);
  ASSERT_THAT(evaluation, IsOk());
  EXPECT_TRUE(evaluation->windows().empty());
  EXPECT_EQ(evaluation->clips().size(), 4u);
}

// A part a clip did not capture (exactly at rest throughout) stays out of
// the statistics, the per-part window lists and the seconds counted.
TEST(TrainingSetPartsTest, UncapturedPartsStayOutOfStatisticsAndWindows) {
  const std::string dir = testing::MakeTempDir("training_set_parts") + "/beat2";
  data::SyntheticDatasetOptions options;
  options.num_speakers = 2;
  options.clips_per_speaker = 4;  // Some in the train split.
  ASSERT_THAT(data::WriteSyntheticBeat2Dataset(dir, options), IsOk());
  for (const auto& entry : std::filesystem::directory_iterator(dir + "/smplxflame_30")) {
    if (entry.path().stem().string().rfind("2_", 0) != 0) continue;
    absl::StatusOr<motion::MotionClip> clip = motion::ReadBeat2Npz(entry.path().string());
    ASSERT_THAT(clip, IsOk());
    for (int t = 0; t < clip->num_frames; ++t) {
      float* pose = clip->poses.data() + static_cast<size_t>(t) * motion::kPoseDims;
      std::fill(pose + motion::kLeftHandOffset, pose + motion::kPoseDims, 0.0f);
    }
    ASSERT_THAT(motion::WriteBeat2Npz(entry.path().string(), *clip), IsOk());
  }
  DataSource both;
  both.data_dir = dir;
  DataSource first_only = both;
  first_only.speakers = {1};
  absl::StatusOr<data::Beat2Dataset> all = OpenDataset(both, false), one = OpenDataset(first_only, false);
  ASSERT_THAT(all, IsOk());
  ASSERT_THAT(one, IsOk());
  absl::StatusOr<motion::Normalizer> mixed = NormalizerFromData(*all), alone = NormalizerFromData(*one);
  ASSERT_THAT(mixed, IsOk());
  ASSERT_THAT(alone, IsOk());
  // The hands' statistics are speaker 1's alone; the upper body's are not.
  for (int d = motion::kHandsOffset; d < motion::kHandsOffset + motion::kHandsDims; ++d) {
    ASSERT_FLOAT_EQ(mixed->mean()[d], alone->mean()[d]) << "hands dim " << d;
  }
  bool upper_differs = false;
  for (int d = 0; d < motion::kUpperDims; ++d) upper_differs = upper_differs || mixed->mean()[d] != alone->mean()[d];
  EXPECT_TRUE(upper_differs);

  model::ModelConfig config = model::SmallConfig();
  config.speakers = SpeakersOf(*all);
  config.default_speaker_id = config.speakers[0].id;
  absl::StatusOr<TrainingSet> set = TrainingSet::Create(*all, *mixed, config, 20);
  ASSERT_THAT(set, IsOk());
  const int second = config.SpeakerIndex("2");
  ASSERT_GE(second, 0);
  EXPECT_TRUE(set->WindowsOfSpeaker(second, motion::BodyPart::kHands).empty());
  EXPECT_EQ(set->WindowsOfSpeaker(second, motion::BodyPart::kUpper), set->WindowsOfSpeaker(second));
  const auto& seconds = set->coverage().seconds_of_speaker_part[second];
  EXPECT_EQ(seconds[static_cast<int>(motion::BodyPart::kHands)], 0.0);
  EXPECT_GT(seconds[static_cast<int>(motion::BodyPart::kUpper)], 0.0);
}

}  // namespace
}  // namespace persona::train
