// persona-eval's pipeline on a model trained briefly on a generated
// three-speaker BEAT2-layout dataset: every row and metric, the probe, the
// written files and the model-card section.
#include "core/train/evaluator.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/data/synthetic_dataset.h"
#include "core/train/trainer.h"
#include "core/util/file_io.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::train {
namespace {

namespace fs = std::filesystem;
using ::persona::testing::IsOk;
using ::testing::HasSubstr;

bool IsPng(const std::string& path) {
  absl::StatusOr<std::string> bytes = ReadFileToString(path);
  return bytes.ok() && bytes->size() > 100 && bytes->compare(0, 8, "\x89PNG\r\n\x1a\n") == 0;
}

class EvaluatorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string(testing::MakeTempDir("evaluator_test"));
    data::SyntheticDatasetOptions data;
    data.num_speakers = 3;
    data.clips_per_speaker = 4;
    ASSERT_THAT(data::WriteSyntheticBeat2Dataset(DataDir(), data), IsOk());
    TrainOptions train;
    train.data.data_dir = DataDir();
    train.out_dir = *root_ + "/run";
    train.stage1_steps = 8;
    train.stage2_steps = 8;
    train.batch = 4;
    train.checkpoint_every = 0;
    train.progress = false;
    absl::StatusOr<TrainResult> result = RunTraining(train);
    ASSERT_THAT(result, IsOk());
    model_dir_ = new std::string(result->model_dir);
  }
  static void TearDownTestSuite() {
    delete model_dir_;
    delete root_;
    model_dir_ = nullptr;
    root_ = nullptr;
  }
  static std::string DataDir() { return *root_ + "/beat2"; }
  static EvalOptions Options(const std::string& out) {
    EvalOptions options;
    options.model_dir = *model_dir_;
    options.data.data_dir = DataDir();
    options.out_dir = out;
    options.train_log = *root_ + "/run/train_log.csv";
    options.generation_runs = 2;
    return options;
  }

  static std::string* root_;
  static std::string* model_dir_;
};

std::string* EvaluatorTest::root_ = nullptr;
std::string* EvaluatorTest::model_dir_ = nullptr;

TEST_F(EvaluatorTest, ReportsEveryRowAndMetricAgainstTheBaselines) {
  ASSERT_NE(model_dir_, nullptr);
  const std::string out = *root_ + "/eval";
  absl::StatusOr<EvalReport> report = RunEvaluation(Options(out));
  ASSERT_THAT(report, IsOk());
  EXPECT_EQ(report->sequences, 3);  // The test clip of each speaker.
  ASSERT_EQ(report->rows.size(), 8u);
  for (const char* name : {kGroundTruthRow, kReconstructionRow, kGenerationRow, kLowLatencyRow, kLiveRow,
                           kMeanPoseRow, kReplayRow, kReplayOffsetsRow}) {
    ASSERT_NE(report->Row(name), nullptr) << name;
  }
  const EvalRow& truth = *report->Row(kGroundTruthRow);
  EXPECT_EQ(truth.metrics.at("fgd").mean, 0.0);
  EXPECT_TRUE(truth.metrics.at("l1div").available);
  for (const char* name : {kReconstructionRow, kGenerationRow, kLowLatencyRow, kLiveRow, kMeanPoseRow, kReplayRow}) {
    const EvalRow& row = *report->Row(name);
    for (const char* metric : {"jrmse_upper", "jrmse_hands", "jrmse_lower", "jrmse_face", "jrmse", "fgd", "l1div"}) {
      ASSERT_TRUE(row.metrics.at(metric).available) << name << " " << metric;
      EXPECT_TRUE(std::isfinite(row.metrics.at(metric).mean)) << name << " " << metric;
      EXPECT_GE(row.metrics.at(metric).mean, 0.0) << name << " " << metric;
    }
    EXPECT_GT(row.metrics.at("fgd").mean, 0.0) << name;
  }
  // The offsets row spreads over different start frames, of which the
  // baseline's is one; it is no baseline the comparisons name.
  EXPECT_GT(report->Row(kReplayOffsetsRow)->metrics.at("fgd").std, 0.0);
  for (const std::string& line : report->comparisons) EXPECT_THAT(line, ::testing::Not(HasSubstr("offsets")));
  // A pose held still has no diversity and no motion beats.
  EXPECT_EQ(report->Row(kMeanPoseRow)->metrics.at("l1div").mean, 0.0);
  EXPECT_GT(report->Row(kGenerationRow)->metrics.at("l1div").mean, 0.0);
  EXPECT_FALSE(report->comparisons.empty());
  EXPECT_THAT(report->Markdown(), HasSubstr("| generation |"));
  // The listening measures: overall and per held-out clip for every row;
  // motion measures for what moves, the silence case for generation only.
  ASSERT_EQ(report->sequence_names.size(), 3u);
  for (const char* name : {kGroundTruthRow, kGenerationRow, kLowLatencyRow, kLiveRow, kReplayRow}) {
    const EvalRow& row = *report->Row(name);
    ASSERT_EQ(row.listening_by_sequence.size(), 3u) << name;
    for (const char* metric : {"jitter_upper", "wrist_3_8hz", "join_quality", "join_low_latency", "join_live"}) {
      ASSERT_TRUE(row.listening.at(metric).available) << name << " " << metric;
      EXPECT_GT(row.listening.at(metric).mean, 0.0) << name << " " << metric;
    }
  }
  for (const char* name : {kGenerationRow, kLowLatencyRow, kLiveRow}) {
    const MetricValue& silence = report->Row(name)->listening.at("silence10_speed_ratio");
    ASSERT_TRUE(silence.available) << name;
    EXPECT_LT(silence.mean, 1.0) << name << ": the avatar settles in 10 s of silence";
  }
  EXPECT_FALSE(report->Row(kGroundTruthRow)->listening.at("silence10_speed_ratio").available);
  EXPECT_FALSE(report->Row(kMeanPoseRow)->listening.at("jitter_upper").available) << "a held pose has no jitter";
  EXPECT_THAT(report->Markdown(), HasSubstr("Listening measures, all held-out sequences"));
  for (const std::string& clip : report->sequence_names) {
    EXPECT_TRUE(fs::exists(out + "/generated/" + clip + "_quality.npz")) << clip;
    EXPECT_TRUE(fs::exists(out + "/generated/" + clip + "_live.npz")) << clip;
    EXPECT_TRUE(fs::exists(out + "/generated/" + clip + "_reconstruction.npz")) << clip;
  }
  for (const char* file : {"eval.md", "eval.csv", "eval.json"}) EXPECT_TRUE(fs::exists(out + "/" + file)) << file;
  EXPECT_TRUE(IsPng(out + "/part_errors.png"));
  EXPECT_TRUE(IsPng(out + "/training_curves.png"));
  absl::StatusOr<std::string> json = ReadFileToString(out + "/eval.json");
  ASSERT_THAT(json, IsOk());
  nlohmann::json parsed = nlohmann::json::parse(*json);
  EXPECT_TRUE(parsed["rows"].contains(kGenerationRow));
  EXPECT_TRUE(parsed["listening"][kLowLatencyRow]["all"].contains("jaw_rms_r"));
  EXPECT_EQ(parsed["probe"]["applicable"], true);
}

TEST_F(EvaluatorTest, ProbeClassifiesSpeakersFromContentAndStyleLatents) {
  ASSERT_NE(model_dir_, nullptr);
  EvalOptions options = Options("");
  options.generation_runs = 1;
  absl::StatusOr<EvalReport> report = RunEvaluation(options);
  ASSERT_THAT(report, IsOk());
  const ProbeResult& probe = report->probe;
  ASSERT_TRUE(probe.applicable) << probe.reason;
  EXPECT_EQ(probe.num_speakers, 3);
  EXPECT_NEAR(probe.chance, 1.0 / 3, 1e-12);
  for (const char* kind : {"content", "style"}) {
    for (const char* part : {"upper", "hands", "lower", "all"}) {
      const double accuracy = probe.accuracy.at(kind).at(part);
      EXPECT_GE(accuracy, 0.0);
      EXPECT_LE(accuracy, 1.0);
    }
  }
  // The synthetic speakers differ in gesture size, tempo and handedness, so
  // the style latents of even a briefly trained RVQ-VAE tell them apart.
  EXPECT_GT(probe.accuracy.at("style").at("all"), probe.chance);

  // Whose style a generation took: one entry per training speaker with a
  // held-out reference, its windows labelled by a classifier that tells
  // the real speakers apart.
  const StyleProbeResult& style = report->style_probe;
  ASSERT_TRUE(style.applicable) << style.reason;
  EXPECT_NEAR(style.chance, 1.0 / 3, 1e-12);
  EXPECT_GT(style.real_accuracy, 0.6) << "the classifier must know the real speakers for the probe to mean much";
  ASSERT_EQ(style.speakers.size(), 3u);
  double id_accuracy_sum = 0;
  for (const StyleProbeResult::Speaker& s : style.speakers) {
    EXPECT_GT(s.windows, 0) << s.name;
    EXPECT_GE(s.accuracy, 0.0);
    EXPECT_LE(s.accuracy, 1.0);
    EXPECT_GE(s.id_accuracy, 0.0);
    EXPECT_LE(s.id_accuracy, 1.0);
    id_accuracy_sum += s.id_accuracy;
    EXPECT_EQ(s.parts, "upper, hands, lower");
    EXPECT_GT(s.real.wrist_speed, 0) << s.name;
    EXPECT_GE(s.stats_closer, 0);
    EXPECT_LE(s.stats_closer, 3);
  }
  EXPECT_NEAR(style.id_accuracy, id_accuracy_sum / 3, 1e-12);
  EXPECT_THAT(report->Markdown(), HasSubstr("Generated-style probe"));
  EXPECT_THAT(report->Markdown(), HasSubstr("as its speaker_id"));
}

TEST_F(EvaluatorTest, ProbeIsNotApplicableWithOneSpeaker) {
  ASSERT_NE(model_dir_, nullptr);
  EvalOptions options = Options("");
  options.generation_runs = 1;
  options.data.speakers = {2};
  absl::StatusOr<EvalReport> report = RunEvaluation(options);
  ASSERT_THAT(report, IsOk());
  EXPECT_FALSE(report->probe.applicable);
  EXPECT_THAT(report->probe.reason, HasSubstr("1 speaker"));
  EXPECT_FALSE(report->style_probe.applicable);
  EXPECT_THAT(report->style_probe.reason, HasSubstr("1 speaker"));
  EXPECT_THAT(report->Markdown(), HasSubstr("not applicable"));
}

TEST_F(EvaluatorTest, UpdatingTheModelCardReplacesItsEvaluationSection) {
  ASSERT_NE(model_dir_, nullptr);
  const std::string copy = *root_ + "/card_model";
  fs::create_directories(copy);
  for (const char* file : {"config.json", "model.safetensors", "MODEL_CARD.md"}) {
    fs::copy_file(*model_dir_ + "/" + file, copy + "/" + file, fs::copy_options::overwrite_existing);
  }
  EvalOptions options = Options("");
  options.model_dir = copy;
  options.generation_runs = 1;
  options.update_model_card = true;
  ASSERT_THAT(RunEvaluation(options), IsOk());
  ASSERT_THAT(RunEvaluation(options), IsOk());
  absl::StatusOr<std::string> card = ReadFileToString(copy + "/MODEL_CARD.md");
  ASSERT_THAT(card, IsOk());
  EXPECT_THAT(*card, HasSubstr("## Training"));
  const size_t first = card->find("## Held-out evaluation");
  ASSERT_NE(first, std::string::npos);
  EXPECT_EQ(card->find("## Held-out evaluation", first + 1), std::string::npos);
}

}  // namespace
}  // namespace persona::train
