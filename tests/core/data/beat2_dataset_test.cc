#include "core/data/beat2_dataset.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include "core/audio/audio_file.h"
#include "core/data/phonemes.h"
#include "core/data/sem_file.h"
#include "core/data/synthetic_dataset.h"
#include "core/motion/motion_clip.h"
#include "core/util/file_io.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::data {
namespace {

using ::persona::testing::StatusIs;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::UnorderedElementsAreArray;

constexpr double kClipSeconds = 6.0;  // 180 frames.

// One synthetic dataset for the suite: 3 speakers x 4 clips, every 3rd clip
// without a TextGrid and every 4th without a sem file.
class Beat2DatasetTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string(persona::testing::MakeTempDir("beat2_dataset"));
    info_ = new std::vector<SyntheticClipInfo>();
    SyntheticDatasetOptions options;
    options.clip_seconds = kClipSeconds;
    options.omit_textgrid_every = 3;
    options.omit_sem_every = 4;
    ASSERT_THAT(WriteSyntheticBeat2Dataset(*root_, options, info_), persona::testing::IsOk());
  }
  static void TearDownTestSuite() {
    delete root_;
    delete info_;
  }

  static std::vector<std::string> IdsWhere(const std::string& split, bool (*pick)(const SyntheticClipInfo&)) {
    std::vector<std::string> ids;
    for (const SyntheticClipInfo& clip : *info_) {
      if (clip.split == split && pick(clip)) ids.push_back(clip.id);
    }
    return ids;
  }

  static std::string* root_;
  static std::vector<SyntheticClipInfo>* info_;
};

std::string* Beat2DatasetTest::root_ = nullptr;
std::vector<SyntheticClipInfo>* Beat2DatasetTest::info_ = nullptr;

TEST_F(Beat2DatasetTest, LoadsTheTrainSplitWithLabelsAndReportsWhatIsMissing) {
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset dataset, Beat2Dataset::Open(*root_, {}));
  ASSERT_EQ(dataset.clips().size(), 6u);  // Clips 2 and 3 of each speaker.
  EXPECT_THAT(dataset.SpeakerIds(), ElementsAre(1, 2, 3));
  const Beat2LoadReport& report = dataset.report();
  EXPECT_EQ(report.clips_listed, 6);
  EXPECT_EQ(report.clips_loaded, 6);
  EXPECT_THAT(report.missing_textgrid,
              UnorderedElementsAreArray(IdsWhere("train", [](const SyntheticClipInfo& c) { return !c.has_textgrid; })));
  EXPECT_THAT(report.missing_sem,
              UnorderedElementsAreArray(IdsWhere("train", [](const SyntheticClipInfo& c) { return !c.has_sem; })));
  EXPECT_FALSE(report.missing_textgrid.empty());
  EXPECT_FALSE(report.missing_sem.empty());
  EXPECT_EQ(report.frames_trimmed, 0);
  EXPECT_EQ(report.unknown_phone_frames, 0);
  EXPECT_THAT(report.Summary(), HasSubstr("no TextGrid, text losses off"));

  for (const Beat2Clip& clip : dataset.clips()) {
    SCOPED_TRACE(clip.id);
    EXPECT_EQ(clip.num_frames, 180);
    EXPECT_EQ(clip.features.num_frames, 180);
    EXPECT_EQ(clip.features.values.size(), 180u * motion::kFrameFeatureDims);
    EXPECT_EQ(clip.audio_features.size(), 180u * audio::kFrameFeatureDims);
    EXPECT_EQ(clip.num_mel_frames, audio::FirstMelFrameOf(180));
    EXPECT_EQ(clip.mel_frames.size(), static_cast<size_t>(clip.num_mel_frames) * audio::kNumMels);
    EXPECT_EQ(clip.motion.num_frames, 180);
    EXPECT_EQ(clip.speaker_id, clip.id[0] - '0');
    ASSERT_EQ(clip.word_ids.size(), 180u);
    ASSERT_EQ(clip.phones.size(), 180u);
    ASSERT_EQ(clip.sem_category.size(), 180u);
    if (clip.has_text) {
      EXPECT_TRUE(std::all_of(clip.word_ids.begin(), clip.word_ids.end(), [](int id) { return id >= 0; }));
      EXPECT_TRUE(std::any_of(clip.word_ids.begin(), clip.word_ids.end(), [](int id) { return id > 0; }));
      EXPECT_TRUE(std::all_of(clip.phones.begin(), clip.phones.end(),
                              [](int p) { return p >= 0 && p < kNumPhones; }));
      EXPECT_TRUE(std::count(clip.phones.begin(), clip.phones.end(), kSilencePhone) > 0);
      EXPECT_TRUE(std::count(clip.phones.begin(), clip.phones.end(), PhoneIndex("IH1")) +
                      std::count(clip.phones.begin(), clip.phones.end(), PhoneIndex("EH1")) >
                  0);
    } else {
      EXPECT_TRUE(std::all_of(clip.word_ids.begin(), clip.word_ids.end(), [](int id) { return id == -1; }));
      EXPECT_TRUE(std::all_of(clip.phones.begin(), clip.phones.end(), [](int p) { return p == -1; }));
    }
    if (clip.has_sem) {
      std::set<int> categories(clip.sem_category.begin(), clip.sem_category.end());
      EXPECT_TRUE(categories.count(static_cast<int>(SemanticCategory::kBeat)));
      EXPECT_TRUE(categories.count(0)) << "frames between gestures";
      for (int t = 0; t < clip.num_frames; ++t) {
        if (clip.sem_category[t] == static_cast<int>(SemanticCategory::kBeat)) {
          EXPECT_FLOAT_EQ(clip.sem_intensity[t], 0.1f);
        }
        if (clip.sem_category[t] == 0) {
          EXPECT_EQ(clip.sem_intensity[t], 0.0f);
        }
      }
    } else {
      EXPECT_TRUE(std::all_of(clip.sem_category.begin(), clip.sem_category.end(), [](int c) { return c == -1; }));
    }
  }
  EXPECT_EQ(dataset.vocabulary()[0], "");
  EXPECT_GT(dataset.WordId("hello") + dataset.WordId("gesture") + dataset.WordId("yes"), -3);
  EXPECT_EQ(dataset.WordId("not-a-word"), -1);
}

TEST_F(Beat2DatasetTest, WindowsAre128FramesEvery20) {
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset dataset, Beat2Dataset::Open(*root_, {}));
  const std::vector<WindowRef> windows = dataset.Windows();
  EXPECT_EQ(windows.size(), 6u * 3);  // Starts 0, 20, 40 in 180 frames.
  EXPECT_EQ(windows[2].clip, 0);
  EXPECT_EQ(windows[2].start_frame, 40);
  EXPECT_EQ(windows[3].clip, 1);
  EXPECT_EQ(windows[3].start_frame, 0);
  for (const WindowRef& w : windows) {
    EXPECT_EQ(w.num_frames, 128);
    EXPECT_LE(w.start_frame + w.num_frames, dataset.clips()[w.clip].num_frames);
  }
  EXPECT_EQ(dataset.Windows(180, 1).size(), 6u);
  EXPECT_TRUE(dataset.Windows(181, 1).empty());
  EXPECT_TRUE(dataset.Windows(0, 20).empty());
}

TEST_F(Beat2DatasetTest, SelectsSplitsAndSpeakers) {
  Beat2DatasetOptions options;
  options.split = "val";
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset val, Beat2Dataset::Open(*root_, options));
  EXPECT_EQ(val.clips().size(), 3u);
  options.split = "train";
  options.speakers = {2};
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset speaker2, Beat2Dataset::Open(*root_, options));
  EXPECT_THAT(speaker2.SpeakerIds(), ElementsAre(2));
  EXPECT_EQ(speaker2.clips().size(), 2u);
  options.split = "";
  options.speakers = {};
  options.max_clips = 5;
  options.keep_raw_motion = false;
  options.keep_mel_frames = false;
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset limited, Beat2Dataset::Open(*root_, options));
  EXPECT_EQ(limited.clips().size(), 5u);
  EXPECT_TRUE(limited.clips()[0].motion.poses.empty());
  EXPECT_EQ(limited.clips()[0].motion.betas.size(), 300u);
  EXPECT_TRUE(limited.clips()[0].mel_frames.empty());
  options.split = "additional";
  EXPECT_THAT(Beat2Dataset::Open(*root_, options), StatusIs(absl::StatusCode::kNotFound, HasSubstr("no clips loaded")));
}

TEST_F(Beat2DatasetTest, FrameRangesPartitionAClip) {
  Beat2DatasetOptions head_options;
  head_options.end_fraction = 0.8;
  Beat2DatasetOptions tail_options;
  tail_options.begin_fraction = 0.8;
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset full, Beat2Dataset::Open(*root_, {}));
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset head, Beat2Dataset::Open(*root_, head_options));
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset tail, Beat2Dataset::Open(*root_, tail_options));
  const Beat2Clip& f = full.clips()[0];
  const Beat2Clip& h = head.clips()[0];
  const Beat2Clip& t = tail.clips()[0];
  EXPECT_EQ(h.num_frames, 144);
  EXPECT_EQ(t.begin_frame, 144);
  EXPECT_EQ(t.num_frames, 36);
  EXPECT_TRUE(std::equal(t.features.values.begin(), t.features.values.end(),
                         f.features.values.begin() + 144 * motion::kFrameFeatureDims));
  EXPECT_TRUE(std::equal(t.audio_features.begin(), t.audio_features.end(),
                         f.audio_features.begin() + 144 * audio::kFrameFeatureDims));
  EXPECT_EQ(t.first_mel_frame, audio::FirstMelFrameOf(144));
  EXPECT_TRUE(std::equal(t.mel_frames.begin(), t.mel_frames.end(),
                         f.mel_frames.begin() + t.first_mel_frame * audio::kNumMels));
  EXPECT_EQ(h.num_mel_frames + t.num_mel_frames, f.num_mel_frames);
  const auto rows = t.MelRowsOfFrames(0, 3);
  EXPECT_EQ(rows.first, 0);
  EXPECT_EQ(rows.second, audio::FirstMelFrameOf(147) - audio::FirstMelFrameOf(144));
  // The tail decodes back to its own frames of the source motion.
  const motion::MotionClip decoded = motion::FeaturesToClip(t.features, t.origin, t.motion.betas);
  for (int i = 0; i < t.num_frames * 3; ++i) EXPECT_NEAR(decoded.trans[i], t.motion.trans[i], 1e-6);
  EXPECT_NEAR(t.origin.x, f.motion.trans[144 * 3], 1e-12);
  Beat2DatasetOptions bad;
  bad.begin_fraction = 0.9;
  bad.end_fraction = 0.5;
  EXPECT_THAT(Beat2Dataset::Open(*root_, bad), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("frame range")));
}

// Copies the shared dataset so a test can damage its copy.
std::string CopyDataset(const std::string& from, const std::string& name) {
  const std::string to = persona::testing::MakeTempDir(name);
  std::filesystem::copy(from, to, std::filesystem::copy_options::recursive | std::filesystem::copy_options::overwrite_existing);
  return to;
}

TEST_F(Beat2DatasetTest, TrimsToTheShorterOfMotionAndAudioAndSkipsMissingFiles) {
  const std::string root = CopyDataset(*root_, "beat2_damaged");
  std::vector<std::string> train;
  for (const SyntheticClipInfo& clip : *info_) {
    if (clip.split == "train") train.push_back(clip.id);
  }
  // Clip A: audio 1 s shorter than its motion. Clip B: no audio. Clip C: no npz.
  audio::AudioBuffer short_audio{16000, 1, std::vector<float>(16000 * 5, 0.01f)};
  PERSONA_ASSERT_OK(audio::WriteAudioFile(root + "/wave16k/" + train[0] + ".wav", short_audio,
                                          audio::AudioFileFormat::kWavPcm16));
  std::filesystem::remove(root + "/wave16k/" + train[1] + ".wav");
  std::filesystem::remove(root + "/smplxflame_30/" + train[2] + ".npz");
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset dataset, Beat2Dataset::Open(root, {}));
  EXPECT_EQ(dataset.clips().size(), 4u);
  EXPECT_EQ(dataset.clips()[0].num_frames, 150);
  EXPECT_EQ(dataset.report().frames_trimmed, 30);
  EXPECT_THAT(dataset.report().missing_audio, ElementsAre(train[1]));
  EXPECT_THAT(dataset.report().missing_motion, ElementsAre(train[2]));
  EXPECT_EQ(dataset.report().clips_listed, 6);
}

TEST_F(Beat2DatasetTest, CorruptFilesAreErrorsNamingTheFile) {
  std::string id;
  for (const SyntheticClipInfo& clip : *info_) {
    if (clip.split == "train" && clip.has_textgrid && clip.has_sem) id = clip.id;
  }
  ASSERT_FALSE(id.empty());
  {
    const std::string root = CopyDataset(*root_, "beat2_bad_textgrid");
    PERSONA_ASSERT_OK(WriteStringToFile(root + "/textgrid/" + id + ".TextGrid", "File type = \"ooTextFile\"\n"));
    EXPECT_THAT(Beat2Dataset::Open(root, {}),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(id + ".TextGrid")));
  }
  {
    const std::string root = CopyDataset(*root_, "beat2_bad_sem");
    PERSONA_ASSERT_OK(WriteStringToFile(root + "/sem/" + id + ".txt", "beat\t1\t0\t1\t0.1\n"));
    EXPECT_THAT(Beat2Dataset::Open(root, {}), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(id + ".txt")));
  }
  {
    const std::string root = CopyDataset(*root_, "beat2_bad_npz");
    PERSONA_ASSERT_OK(WriteStringToFile(root + "/smplxflame_30/" + id + ".npz", "PK\x03\x04 truncated"));
    EXPECT_THAT(Beat2Dataset::Open(root, {}), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(id + ".npz")));
  }
  {
    const std::string root = CopyDataset(*root_, "beat2_bad_csv");
    PERSONA_ASSERT_OK(WriteStringToFile(root + "/train_test_split.csv", "id,type\n1_a_0_1_1,train,extra\n"));
    EXPECT_THAT(Beat2Dataset::Open(root, {}),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("train_test_split.csv: line 2")));
  }
  EXPECT_THAT(Beat2Dataset::Open("/nonexistent/beat2", {}),
              StatusIs(absl::StatusCode::kNotFound, HasSubstr("train_test_split.csv")));
}

TEST(SplitCsvTest, ParsesColumnsInAnyOrder) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<SplitRow> rows,
                               ParseSplitCsv("type,id\r\ntrain,2_scott_0_1_1\r\n\ntest, 3_x_0_2_2 \n", "split.csv"));
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[1].id, "3_x_0_2_2");
  EXPECT_EQ(rows[1].type, "test");
  EXPECT_THAT(ParseSplitCsv("name,kind\n", "s.csv"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("lacks the 'id' and 'type'")));
  EXPECT_THAT(ParseSplitCsv("", "s.csv"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("empty")));
  PERSONA_ASSERT_OK_AND_ASSIGN(int speaker, SpeakerIdOf("12_zhao_1_3_3"));
  EXPECT_EQ(speaker, 12);
  EXPECT_THAT(SpeakerIdOf("scott_0_1_1"), StatusIs(absl::StatusCode::kInvalidArgument));
}

// The trainer's default: the one real clip, 80% to train, 20% held out.
TEST(Beat2FixtureClipTest, OpensTheRealClipWithAHeldOutTail) {
  PERSONA_REQUIRE_FIXTURE(npz, "2_scott_0_1_1.npz");
  PERSONA_REQUIRE_FIXTURE(wav, "2_scott_0_1_1.wav");
  Beat2Dataset::ClipFiles files;
  files.motion_npz = npz;
  files.audio = wav;
  Beat2DatasetOptions train_options;
  train_options.end_fraction = 0.8;
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset train, Beat2Dataset::OpenClip(files, train_options));
  Beat2DatasetOptions eval_options;
  eval_options.begin_fraction = 0.8;
  PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset eval, Beat2Dataset::OpenClip(files, eval_options));
  ASSERT_EQ(train.clips().size(), 1u);
  const Beat2Clip& head = train.clips()[0];
  const Beat2Clip& tail = eval.clips()[0];
  EXPECT_EQ(head.id, "2_scott_0_1_1");
  EXPECT_EQ(head.speaker_id, 2);
  // Motion 1906 frames, audio 1923: trimmed to 1906, split at 1525.
  EXPECT_EQ(train.report().frames_trimmed, 17);
  EXPECT_EQ(head.num_frames, 1525);
  EXPECT_EQ(tail.begin_frame, 1525);
  EXPECT_EQ(tail.num_frames, 381);
  EXPECT_FALSE(head.has_text);
  EXPECT_FALSE(head.has_sem);
  EXPECT_THAT(train.report().missing_textgrid, ElementsAre("2_scott_0_1_1"));
  EXPECT_THAT(train.report().missing_sem, ElementsAre("2_scott_0_1_1"));
  EXPECT_EQ(train.Windows().size(), static_cast<size_t>((1525 - 128) / 20 + 1));
  EXPECT_EQ(eval.Windows().size(), static_cast<size_t>((381 - 128) / 20 + 1));
  EXPECT_NEAR(tail.origin.x, tail.motion.trans[0], 0);
}

// Where the jaw opening best follows the TextGrid's vowels: the lag (in
// frames, motion behind the words when positive) in [-max_lag, max_lag] with
// the highest correlation, and that correlation.
std::pair<int, double> JawVowelLag(const Beat2Clip& clip, int max_lag) {
  std::vector<double> jaw(clip.num_frames), vowel(clip.num_frames);
  for (int t = 0; t < clip.num_frames; ++t) {
    const float* pose = clip.motion.poses.data() + static_cast<size_t>(t) * motion::kPoseDims + motion::kJawOffset;
    jaw[t] = std::sqrt(pose[0] * pose[0] + pose[1] * pose[1] + pose[2] * pose[2]);
    vowel[t] = clip.phones[t] >= 0 && clip.phones[t] < 3 * kNumVowels ? 1.0 : 0.0;
  }
  auto correlation = [&](int lag) {
    double n = 0, sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
    for (int t = std::max(0, lag); t < clip.num_frames && t - lag < clip.num_frames; ++t) {
      const double a = jaw[t], b = vowel[t - lag];
      n += 1, sa += a, sb += b, saa += a * a, sbb += b * b, sab += a * b;
    }
    return (sab - sa * sb / n) / std::sqrt((saa - sa * sa / n) * (sbb - sb * sb / n));
  };
  std::pair<int, double> best = {0, -2.0};
  for (int lag = -max_lag; lag <= max_lag; ++lag) {
    const double r = correlation(lag);
    if (r > best.second) best = {lag, r};
  }
  return best;
}

// 2_scott_0_2_2's motion comes from an evaluation dump whose alignment with
// its wav was unverified (its jaw follows the loudness only weakly). Its
// TextGrid is aligned with the wav (forced alignment of that audio), and its
// jaw follows the TextGrid's vowels at lag 0 as closely as 2_scott_0_1_1's
// does, in every 10 s stretch: the motion is aligned with the audio.
TEST(Beat2FixtureClipTest, BothScottClipsMoveTheJawWithTheirTextGridsVowelsAtLagZero) {
  for (const char* id : {"2_scott_0_1_1", "2_scott_0_2_2"}) {
    PERSONA_REQUIRE_FIXTURE(npz, std::string(id) + ".npz");
    PERSONA_REQUIRE_FIXTURE(wav, std::string(id) + ".wav");
    PERSONA_REQUIRE_FIXTURE(textgrid, std::string(id) + ".TextGrid");
    Beat2Dataset::ClipFiles files;
    files.motion_npz = npz;
    files.audio = wav;
    files.textgrid = textgrid;
    PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset dataset, Beat2Dataset::OpenClip(files, Beat2DatasetOptions{}));
    const Beat2Clip& clip = dataset.clips()[0];
    ASSERT_TRUE(clip.has_text) << id;
    const auto [lag, r] = JawVowelLag(clip, 60);
    EXPECT_LE(std::abs(lag), 1) << id;
    EXPECT_GT(r, 0.25) << id;
    for (int start = 0; start + 300 <= clip.num_frames; start += 300) {
      Beat2DatasetOptions stretch;
      stretch.begin_fraction = static_cast<double>(start) / clip.num_frames;
      stretch.end_fraction = static_cast<double>(start + 300) / clip.num_frames;
      PERSONA_ASSERT_OK_AND_ASSIGN(Beat2Dataset part, Beat2Dataset::OpenClip(files, stretch));
      EXPECT_LE(std::abs(JawVowelLag(part.clips()[0], 30).first), 2) << id << " from frame " << start;
    }
  }
}

}  // namespace
}  // namespace persona::data
