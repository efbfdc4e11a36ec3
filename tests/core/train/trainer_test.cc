// The training pipeline on a generated BEAT2-layout dataset (3 speakers,
// every label kind): losses fall, exact resume, label-dependent losses
// switch off honestly, checkpoints are safetensors, and the exported model
// loads in the serving GestureModel and generates.
#include "core/train/trainer.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "core/audio/features.h"
#include "core/data/synthetic_dataset.h"
#include "core/model/nn/persona_net.h"
#include "core/model/safetensors.h"
#include "core/model/torch_gesture_model.h"
#include "core/motion/motion_clip.h"
#include "core/train/progress.h"
#include "core/util/file_io.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::train {
namespace {

namespace fs = std::filesystem;
using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

TrainOptions Options(const std::string& data_dir, const std::string& out, int64_t stage1, int64_t stage2,
                     int batch) {
  TrainOptions options;
  options.data.data_dir = data_dir;
  options.out_dir = out;
  options.stage1_steps = stage1;
  options.stage2_steps = stage2;
  options.batch = batch;
  options.checkpoint_every = 0;
  options.progress = false;
  options.seed = 11;
  return options;
}

double MeanOf(const std::vector<StepLog>& steps, int stage, const std::string& column, bool first, size_t count) {
  std::vector<double> values;
  for (const StepLog& log : steps) {
    auto it = log.values.find(column);
    if (log.stage == stage && it != log.values.end()) values.push_back(it->second);
  }
  EXPECT_GE(values.size(), 2 * count) << column;
  double sum = 0;
  for (size_t i = 0; i < count; ++i) sum += first ? values[i] : values[values.size() - 1 - i];
  return sum / static_cast<double>(count);
}

// The CSV without its wall-clock column, for comparing runs.
std::vector<std::string> LogWithoutTimes(const std::string& path) {
  absl::StatusOr<CsvTable> table = ReadCsv(path);
  EXPECT_TRUE(table.ok()) << table.status();
  std::vector<std::string> rows;
  for (const auto& row : table->rows) {
    std::string line;
    for (const std::string& column : table->columns) {
      if (column != "elapsed_s") line += row.at(column) + ",";
    }
    rows.push_back(line);
  }
  return rows;
}

// The model card's table of final training losses.
std::string FinalLossesOf(const std::string& model_dir) {
  absl::StatusOr<std::string> card = ReadFileToString(model_dir + "/MODEL_CARD.md");
  EXPECT_THAT(card, IsOk());
  if (!card.ok()) return "";
  const size_t begin = card->find("Final training losses");
  EXPECT_NE(begin, std::string::npos) << *card;
  if (begin == std::string::npos) return "";
  return card->substr(begin, card->find("\n## ", begin) - begin);
}

class TrainerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string(testing::MakeTempDir("trainer_test"));
    data::SyntheticDatasetOptions data;
    data.num_speakers = 3;
    data.clips_per_speaker = 4;
    data.clip_seconds = 8.0;
    ASSERT_THAT(data::WriteSyntheticBeat2Dataset(*root_ + "/beat2", data), IsOk());
  }
  static void TearDownTestSuite() {
    delete root_;
    root_ = nullptr;
  }
  static std::string DataDir() { return *root_ + "/beat2"; }

  // A run of the synthetic data into <root>/<name>.
  static TrainResult Train(const std::string& name, int64_t stage1, int64_t stage2, int batch) {
    absl::StatusOr<TrainResult> result = RunTraining(Options(DataDir(), *root_ + "/" + name, stage1, stage2, batch));
    EXPECT_THAT(result, IsOk());
    return result.ok() ? *std::move(result) : TrainResult();
  }

  static std::string* root_;
};

std::string* TrainerTest::root_ = nullptr;

TEST_F(TrainerTest, EachStagesLossFallsOverAShortRun) {
  const TrainResult run = Train("short_run", 40, 40, 8);
  ASSERT_TRUE(run.finished);
  ASSERT_EQ(run.steps.size(), 80u);
  // The speaker-contrastive term of 8-clip batches from 3 speakers swings by
  // +-1 from batch to batch and dominates the total; 10-step means hide it.
  EXPECT_LT(MeanOf(run.steps, 1, "loss", false, 10), 0.92 * MeanOf(run.steps, 1, "loss", true, 10));
  EXPECT_LT(MeanOf(run.steps, 1, "phoneme", false, 5), 0.9 * MeanOf(run.steps, 1, "phoneme", true, 5));
  // On the synthetic motion the rotations and velocities start near their
  // floor (0.04 rad; velocity falls 1-5 % over 40 steps whatever the
  // contrastive weight, 0 to 1); the translation/expression term shows the fall.
  EXPECT_LT(MeanOf(run.steps, 1, "rec_l1", false, 5), 0.95 * MeanOf(run.steps, 1, "rec_l1", true, 5));
  EXPECT_LT(MeanOf(run.steps, 1, "velocity", false, 5), MeanOf(run.steps, 1, "velocity", true, 5));
  EXPECT_LT(MeanOf(run.steps, 2, "cmt_loss", false, 5), 0.9 * MeanOf(run.steps, 2, "cmt_loss", true, 5));
  EXPECT_LT(MeanOf(run.steps, 2, "srt_loss", false, 5), 0.9 * MeanOf(run.steps, 2, "srt_loss", true, 5));
}

TEST_F(TrainerTest, LabelledMultiSpeakerDataTurnsEveryLossOn) {
  TrainOptions options = Options(DataDir(), *root_ + "/labelled", 8, 1, 8);
  options.acceleration_weight = 2;  // the one loss that is off unless asked for
  absl::StatusOr<TrainResult> trained = RunTraining(options);
  ASSERT_THAT(trained, IsOk());
  const TrainResult& run = *trained;
  for (const LossSwitch& loss : run.losses) EXPECT_TRUE(loss.on) << loss.name << ": " << loss.reason;
  int semantic = 0, phoneme = 0, contrastive = 0;
  for (const StepLog& log : run.steps) {
    if (log.stage != 1) continue;
    semantic += log.values.count("semantic");
    phoneme += log.values.count("phoneme");
    contrastive += log.values.count("contrastive");
  }
  EXPECT_EQ(semantic, 8);
  EXPECT_EQ(phoneme, 8);
  // Batches of 8 from 3 speakers nearly always hold positive and negative pairs.
  EXPECT_GE(contrastive, 6);
}

TEST_F(TrainerTest, MissingLabelsAndOneSpeakerSwitchLossesOffAndSayWhy) {
  const std::string data_dir = *root_ + "/unlabelled";
  data::SyntheticDatasetOptions data;
  data.num_speakers = 2;
  data.clips_per_speaker = 3;
  data.omit_textgrid_every = 1;
  data.omit_sem_every = 1;
  ASSERT_THAT(data::WriteSyntheticBeat2Dataset(data_dir, data), IsOk());
  TrainOptions options = Options(data_dir, *root_ + "/unlabelled_run", 2, 2, 4);
  options.data.speakers = {1};
  absl::StatusOr<TrainResult> result = RunTraining(options);
  ASSERT_THAT(result, IsOk());
  std::map<std::string, const LossSwitch*> by_name;
  for (const LossSwitch& loss : result->losses) by_name[loss.name] = &loss;
  // Without sem labels psi learns the motion-activity classes.
  EXPECT_TRUE(by_name.at("semantic multi-label BCE (psi)")->on);
  EXPECT_THAT(by_name.at("semantic multi-label BCE (psi)")->reason, HasSubstr("motion-activity classes"));
  EXPECT_FALSE(by_name.at("phoneme CE on content latents")->on);
  EXPECT_THAT(by_name.at("phoneme CE on content latents")->reason, HasSubstr("no TextGrid"));
  EXPECT_FALSE(by_name.at("InfoNCE on style latents")->on);
  EXPECT_THAT(by_name.at("InfoNCE on style latents")->reason, HasSubstr("one speaker"));
  for (const StepLog& log : result->steps) {
    EXPECT_EQ(log.values.count("phoneme") + log.values.count("contrastive"), 0u);
    EXPECT_EQ(log.values.count("semantic"), log.stage == 1 ? 1u : 0u);
  }
  absl::StatusOr<std::string> card = ReadFileToString(result->model_dir + "/MODEL_CARD.md");
  ASSERT_THAT(card, IsOk());
  EXPECT_THAT(*card, HasSubstr("psi learns motion-activity classes"));
  EXPECT_THAT(*card, HasSubstr("## Limits"));
}

// Clips of imported sources rest exactly in the parts they lack (a video
// fit's hands, mocap's face): training runs on what they have, and the card
// counts each speaker's seconds per part.
TEST_F(TrainerTest, ClipsWithoutHandsOrFaceTrainThePartsTheyHave) {
  const std::string data_dir = *root_ + "/partial";
  data::SyntheticDatasetOptions data;
  data.num_speakers = 2;
  data.clips_per_speaker = 3;
  data.clip_seconds = 8.0;
  ASSERT_THAT(data::WriteSyntheticBeat2Dataset(data_dir, data), IsOk());
  int rewritten = 0;
  for (const auto& entry : fs::directory_iterator(data_dir + "/smplxflame_30")) {
    // Speaker 1's clips are faceless (mocap), speaker 2's handless (video).
    const bool faceless = entry.path().stem().string().rfind("1_", 0) == 0;
    absl::StatusOr<motion::MotionClip> clip = motion::ReadBeat2Npz(entry.path().string());
    ASSERT_THAT(clip, IsOk());
    for (int t = 0; t < clip->num_frames; ++t) {
      float* pose = clip->poses.data() + static_cast<size_t>(t) * motion::kPoseDims;
      if (faceless) {
        std::fill(pose + motion::kJawOffset, pose + motion::kJawOffset + 3, 0.0f);
      } else {
        std::fill(pose + motion::kLeftHandOffset, pose + motion::kPoseDims, 0.0f);
      }
    }
    if (faceless) std::fill(clip->expressions.begin(), clip->expressions.end(), 0.0f);
    ASSERT_THAT(motion::WriteBeat2Npz(entry.path().string(), *clip), IsOk());
    ++rewritten;
  }
  ASSERT_EQ(rewritten, 6);
  absl::StatusOr<TrainResult> result = RunTraining(Options(data_dir, *root_ + "/partial_run", 6, 6, 8));
  ASSERT_THAT(result, IsOk());
  for (const StepLog& log : result->steps) {
    for (const auto& [name, value] : log.values) EXPECT_TRUE(std::isfinite(value)) << name << " at " << log.step;
  }
  absl::StatusOr<std::string> card = ReadFileToString(result->model_dir + "/MODEL_CARD.md");
  ASSERT_THAT(card, IsOk());
  EXPECT_THAT(*card, HasSubstr("| speaker | upper | hands | lower | face |"));
  // Per speaker: seconds of upper, hands, lower, face.
  auto row_of = [&](const std::string& speaker_id) {
    std::vector<double> seconds;
    const size_t row = card->find("(id " + speaker_id + ") |");
    EXPECT_NE(row, std::string::npos) << *card;
    if (row == std::string::npos) return seconds;
    const std::vector<std::string> cells =
        absl::StrSplit(card->substr(row, card->find('\n', row) - row), '|', absl::SkipWhitespace());
    for (size_t i = 1; i < cells.size(); ++i) {
      double value = -1;
      EXPECT_TRUE(absl::SimpleAtod(absl::StripAsciiWhitespace(cells[i]), &value)) << cells[i];
      seconds.push_back(value);
    }
    return seconds;
  };
  const std::vector<double> mocap = row_of("1"), video = row_of("2");
  ASSERT_EQ(mocap.size(), 4u);
  ASSERT_EQ(video.size(), 4u);
  EXPECT_GT(mocap[0], 0);
  EXPECT_EQ(mocap[1], mocap[0]);
  EXPECT_EQ(mocap[3], 0.0);
  EXPECT_EQ(video[1], 0.0);
  EXPECT_EQ(video[3], video[0]);
}

TEST_F(TrainerTest, ResumingReproducesTheUninterruptedRunExactly) {
  const TrainOptions straight = Options(DataDir(), *root_ + "/straight", 4, 4, 4);
  absl::StatusOr<TrainResult> reference = RunTraining(straight);
  ASSERT_THAT(reference, IsOk());
  ASSERT_EQ(reference->steps.size(), 8u);

  TrainOptions interrupted = Options(DataDir(), *root_ + "/interrupted", 4, 4, 4);
  interrupted.stop_after_step = 2;  // Inside stage 1 ...
  absl::StatusOr<TrainResult> first = RunTraining(interrupted);
  ASSERT_THAT(first, IsOk());
  EXPECT_FALSE(first->finished);
  interrupted.resume = true;
  interrupted.stop_after_step = 6;  // ... and inside stage 2.
  absl::StatusOr<TrainResult> second = RunTraining(interrupted);
  ASSERT_THAT(second, IsOk());
  EXPECT_EQ(second->resumed_from_step, 2);
  interrupted.stop_after_step = 0;
  absl::StatusOr<TrainResult> third = RunTraining(interrupted);
  ASSERT_THAT(third, IsOk());
  EXPECT_TRUE(third->finished);
  EXPECT_EQ(third->resumed_from_step, 6);

  std::vector<StepLog> resumed = first->steps;
  resumed.insert(resumed.end(), second->steps.begin(), second->steps.end());
  resumed.insert(resumed.end(), third->steps.begin(), third->steps.end());
  ASSERT_EQ(resumed.size(), reference->steps.size());
  for (size_t i = 0; i < resumed.size(); ++i) {
    EXPECT_EQ(resumed[i].global_step, reference->steps[i].global_step);
    // Bit-identical losses, not merely close ones.
    EXPECT_EQ(resumed[i].values, reference->steps[i].values) << "global step " << resumed[i].global_step;
  }
  EXPECT_EQ(LogWithoutTimes(*root_ + "/interrupted/train_log.csv"), LogWithoutTimes(*root_ + "/straight/train_log.csv"));
  absl::StatusOr<std::string> a = ReadFileToString(reference->model_dir + "/model.safetensors");
  absl::StatusOr<std::string> b = ReadFileToString(third->model_dir + "/model.safetensors");
  ASSERT_THAT(a, IsOk());
  ASSERT_THAT(b, IsOk());
  EXPECT_TRUE(*a == *b) << "the exported weights differ";

  // The card sums up the whole run, not only the last invocation's steps.
  const std::string straight_losses = FinalLossesOf(reference->model_dir);
  EXPECT_THAT(straight_losses, HasSubstr("| 1 | rec_l1 |"));
  EXPECT_THAT(straight_losses, HasSubstr("| 2 | cmt_loss |"));
  EXPECT_EQ(FinalLossesOf(third->model_dir), straight_losses);
}

TEST_F(TrainerTest, ResumeRefusesOptionsThatChangeTheNumbers) {
  TrainOptions options = Options(DataDir(), *root_ + "/changed", 3, 2, 4);
  options.stop_after_step = 1;
  ASSERT_THAT(RunTraining(options), IsOk());
  options.resume = true;
  options.stop_after_step = 0;
  options.batch = 6;
  EXPECT_THAT(RunTraining(options), StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("batch")));
  TrainOptions fresh = Options(DataDir(), *root_ + "/nothing_to_resume", 3, 2, 4);
  fresh.resume = true;
  EXPECT_THAT(RunTraining(fresh), StatusIs(absl::StatusCode::kNotFound));
}

TEST_F(TrainerTest, CheckpointsAreSafetensorsWithEveryStateAndArePruned) {
  TrainOptions options = Options(DataDir(), *root_ + "/checkpoints", 3, 4, 4);
  options.checkpoint_every = 2;
  options.keep_checkpoints = 2;
  ASSERT_THAT(RunTraining(options), IsOk());
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(options.out_dir + "/checkpoints")) {
    names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  EXPECT_THAT(names, ::testing::ElementsAre("checkpoint_00000004.safetensors", "checkpoint_00000006.safetensors"));
  absl::StatusOr<model::SafetensorsFile> file =
      model::ReadSafetensorsFile(options.out_dir + "/checkpoints/checkpoint_00000006.safetensors");
  ASSERT_THAT(file, IsOk());
  EXPECT_EQ(file->tensors.at("rng.torch_cpu").dtype, model::TensorDtype::kU8);
  EXPECT_EQ(file->tensors.at("rng.trainer").dtype, model::TensorDtype::kU8);
  EXPECT_EQ(file->tensors.at("data.stage2_order").dtype, model::TensorDtype::kI64);
  EXPECT_TRUE(file->tensors.count("model.rvq.upper_quantizer0.code_count"));  // EMA statistics.
  EXPECT_EQ(file->tensors.at("optim.cmt.cmt.upper.token_embedding.weight.step").dtype, model::TensorDtype::kI64);
  EXPECT_TRUE(file->tensors.count("optim.srt.srt.hands.style_embedding.exp_avg_sq"));
  EXPECT_TRUE(file->metadata.count("train_state"));
}

// The tensors of an exported model or a checkpoint ("model." names) under
// `prefix`, as raw bytes by name.
std::map<std::string, std::string> TensorsUnder(const std::string& path, const std::string& prefix) {
  absl::StatusOr<model::SafetensorsFile> file = model::ReadSafetensorsFile(path);
  EXPECT_THAT(file, IsOk());
  std::map<std::string, std::string> tensors;
  if (!file.ok()) return tensors;
  for (const auto& [name, record] : file->tensors) {
    std::string key = absl::StartsWith(name, "model.") ? name.substr(6) : name;
    if (absl::StartsWith(key, prefix) && !model::nn::IsTrainingOnlyTensor(key)) tensors[key] = record.data;
  }
  EXPECT_FALSE(tensors.empty()) << path << " has no tensors under " << prefix;
  return tensors;
}

TEST_F(TrainerTest, StageOneTrainsTheRvqVaeAndStageTwoTheCmtsOwnSpeechEncoder) {
  TrainOptions options = Options(DataDir(), *root_ + "/own_speech", 3, 3, 4);
  options.cmt_speech = model::kCmtSpeechOwnEncoder;
  options.checkpoint_every = 1;
  options.keep_checkpoints = 10;
  ASSERT_THAT(RunTraining(options), IsOk());
  const std::string checkpoints = options.out_dir + "/checkpoints/";
  const std::string step1 = checkpoints + "checkpoint_00000001.safetensors";
  const std::string stage1_end = checkpoints + "checkpoint_00000003.safetensors";
  const std::string exported = options.out_dir + "/model/model.safetensors";
  // The CMTs' own encoder ...
  EXPECT_NE(TensorsUnder(step1, "rvq."), TensorsUnder(stage1_end, "rvq."));
  EXPECT_EQ(TensorsUnder(step1, "cmt_speech."), TensorsUnder(stage1_end, "cmt_speech."));
  // ... which stage 2 trains while the RVQ-VAE stays frozen.
  EXPECT_EQ(TensorsUnder(stage1_end, "rvq."), TensorsUnder(exported, "rvq."));
  EXPECT_NE(TensorsUnder(stage1_end, "cmt_speech."), TensorsUnder(exported, "cmt_speech."));

  TrainOptions frozen = Options(DataDir(), *root_ + "/rvq_speech", 1, 1, 4);
  frozen.cmt_speech = model::kCmtSpeechRvqEncoder;
  absl::StatusOr<TrainResult> result = RunTraining(frozen);
  ASSERT_THAT(result, IsOk());
  absl::StatusOr<model::SafetensorsFile> file = model::ReadSafetensorsFile(result->model_dir + "/model.safetensors");
  ASSERT_THAT(file, IsOk());
  for (const auto& [name, record] : file->tensors) EXPECT_FALSE(absl::StartsWith(name, "cmt_speech.")) << name;

  frozen.cmt_speech = "whisper";
  EXPECT_THAT(RunTraining(frozen), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cmt_speech")));
}

TEST_F(TrainerTest, StageOneFromAnotherRunTrainsOnlyStageTwoOnItsTokenizer) {
  TrainOptions source_options = Options(DataDir(), *root_ + "/stage1_source", 3, 2, 4);
  source_options.checkpoint_every = 5;
  absl::StatusOr<TrainResult> trained = RunTraining(source_options);
  ASSERT_THAT(trained, IsOk());
  const TrainResult& source = *trained;
  const std::string source_weights = source.model_dir + "/model.safetensors";
  const std::string source_checkpoint = *root_ + "/stage1_source/checkpoints/checkpoint_00000005.safetensors";
  int attempt = 0;
  for (const std::string& from : {source_weights, source_checkpoint}) {
    TrainOptions options = Options(DataDir(), absl::StrCat(*root_, "/stage1_reused", ++attempt), 3, 2, 4);
    options.stage1_from = from;
    absl::StatusOr<TrainResult> reused = RunTraining(options);
    ASSERT_THAT(reused, IsOk()) << from;
    ASSERT_EQ(reused->steps.size(), 2u) << from;
    for (const StepLog& log : reused->steps) EXPECT_EQ(log.stage, 2);
    EXPECT_EQ(reused->steps.front().global_step, 4);
    const std::string weights = reused->model_dir + "/model.safetensors";
    EXPECT_EQ(TensorsUnder(weights, "rvq."), TensorsUnder(source_weights, "rvq.")) << from;
    EXPECT_NE(TensorsUnder(weights, "cmt."), TensorsUnder(source_weights, "cmt.")) << from;
    absl::StatusOr<std::string> card = ReadFileToString(reused->model_dir + "/MODEL_CARD.md");
    ASSERT_THAT(card, IsOk());
    EXPECT_THAT(*card, HasSubstr(absl::StrCat("| stage 1 (RVQ-VAE) | from `", from, "` |")));
  }

  // Tokens of differently normalised motion would mean other motion.
  TrainOptions other_data = Options(DataDir(), *root_ + "/stage1_other_data", 3, 2, 4);
  other_data.data.max_clips = 3;
  other_data.stage1_from = source_weights;
  EXPECT_THAT(RunTraining(other_data),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("other normalisation statistics")));
  TrainOptions missing = Options(DataDir(), *root_ + "/stage1_missing", 3, 2, 4);
  missing.stage1_from = *root_ + "/no_such_model.safetensors";
  EXPECT_THAT(RunTraining(missing), StatusIs(absl::StatusCode::kNotFound, HasSubstr("no_such_model.safetensors")));
  // A stop inside the stage 1 it skips would never come.
  TrainOptions stop_in_stage1 = Options(DataDir(), *root_ + "/stage1_stop", 3, 2, 4);
  stop_in_stage1.stage1_from = source_weights;
  stop_in_stage1.stop_after_step = 2;
  EXPECT_THAT(RunTraining(stop_in_stage1), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("stage 1")));
  // A checkpoint taken inside stage 1 holds an unfinished RVQ-VAE.
  TrainOptions early = Options(DataDir(), *root_ + "/stage1_early", 3, 2, 4);
  early.stop_after_step = 2;
  ASSERT_THAT(RunTraining(early), IsOk());
  TrainOptions from_early = Options(DataDir(), *root_ + "/stage1_from_early", 3, 2, 4);
  from_early.stage1_from = *root_ + "/stage1_early/checkpoints/checkpoint_00000002.safetensors";
  EXPECT_THAT(RunTraining(from_early),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("inside its stage 1 of 3 steps")));
}

TEST_F(TrainerTest, CheckpointsFromBeforeTheCmtSpeechChoiceResumeAsTheFrozenEncoder) {
  TrainOptions options = Options(DataDir(), *root_ + "/older_checkpoint", 2, 2, 4);
  options.cmt_speech = model::kCmtSpeechRvqEncoder;
  options.stop_after_step = 3;
  ASSERT_THAT(RunTraining(options), IsOk());
  // Rewrite the checkpoint as a build before these options wrote it.
  const std::string path = options.out_dir + "/checkpoints/checkpoint_00000003.safetensors";
  absl::StatusOr<model::SafetensorsFile> file = model::ReadSafetensorsFile(path);
  ASSERT_THAT(file, IsOk());
  nlohmann::json state = nlohmann::json::parse(file->metadata.at("train_state"));
  state["options"].erase("cmt_speech");
  state["options"].erase("stage1_from");
  file->metadata["train_state"] = state.dump();
  ASSERT_THAT(model::WriteSafetensorsFile(path, *file), IsOk());

  // The small preset's default is now the own encoder: not what that run built.
  TrainOptions preset_default = options;
  preset_default.cmt_speech.clear();
  preset_default.stop_after_step = 0;
  preset_default.resume = true;
  EXPECT_THAT(RunTraining(preset_default),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("cmt_speech")));
  TrainOptions as_written = preset_default;
  as_written.cmt_speech = model::kCmtSpeechRvqEncoder;
  absl::StatusOr<TrainResult> resumed = RunTraining(as_written);
  ASSERT_THAT(resumed, IsOk());
  EXPECT_TRUE(resumed->finished);
  EXPECT_EQ(resumed->resumed_from_step, 3);
}

TEST_F(TrainerTest, ExportedModelLoadsInTheServingModelAndGeneratesAWindow) {
  const TrainResult run = Train("export", 3, 3, 4);
  ASSERT_TRUE(run.finished);
  absl::StatusOr<std::unique_ptr<model::GestureModel>> loaded =
      model::LoadGestureModel(run.model_dir, model::ModelLoadOptions());
  ASSERT_THAT(loaded, IsOk());
  model::GestureModel& gesture = **loaded;
  const model::ModelConfig& config = gesture.config();
  ASSERT_EQ(config.num_speakers(), 3);
  for (const model::SpeakerEntry& speaker : config.speakers) EXPECT_TRUE(speaker.has_default_style) << speaker.id;
  EXPECT_NE(gesture.SpeakerBetas(1), std::vector<float>(gesture.SpeakerBetas(1).size(), 0.0f));

  model::WindowRequest request;
  request.speaker_index = 1;
  request.decoding = config.generation;
  request.decoding.steps = 4;
  request.seed = 3;
  std::vector<float> audio(16000 * 5);
  for (size_t i = 0; i < audio.size(); ++i) audio[i] = 0.2f * std::sin(0.05f * i) * (i % 8000 < 4000);
  absl::StatusOr<audio::FrameFeatures> features = audio::ComputeFeatures(audio);
  ASSERT_THAT(features, IsOk());
  request.audio_features.assign(features->values.begin(),
                                features->values.begin() + config.window_frames * audio::kFrameFeatureDims);
  absl::StatusOr<std::vector<model::WindowResult>> results =
      gesture.GenerateWindows(absl::MakeConstSpan(&request, 1), nullptr);
  ASSERT_THAT(results, IsOk());
  ASSERT_EQ(results->size(), 1u);
  const std::vector<float>& motion = (*results)[0].motion_features;
  ASSERT_EQ(motion.size(), static_cast<size_t>(config.window_frames) * motion::kFrameFeatureDims);
  double energy = 0;
  for (float v : motion) {
    ASSERT_TRUE(std::isfinite(v));
    energy += std::abs(v);
  }
  EXPECT_GT(energy, 0.0);
  for (const auto& tokens : (*results)[0].content_tokens) EXPECT_EQ(tokens.size(), 32u);
}

TEST_F(TrainerTest, RunDirectoryHoldsConfigLogAndModel) {
  const TrainResult result = Train("run_directory", 2, 2, 4);
  const std::string run = *root_ + "/run_directory";
  absl::StatusOr<std::string> config = ReadFileToString(run + "/run_config.json");
  ASSERT_THAT(config, IsOk());
  EXPECT_THAT(*config, HasSubstr("\"seed\": 11"));
  EXPECT_THAT(*config, HasSubstr("\"losses\""));
  absl::StatusOr<CsvTable> log = ReadCsv(run + "/train_log.csv");
  ASSERT_THAT(log, IsOk());
  EXPECT_EQ(log->columns, TrainLogColumns());
  EXPECT_EQ(log->rows.size(), 4u);
  for (const char* file : {"config.json", "model.safetensors", "MODEL_CARD.md"}) {
    EXPECT_TRUE(fs::exists(result.model_dir + "/" + file)) << file;
  }
}

TEST(WeightDecayTest, AppliesToWeightMatricesOutsideTheSpeechPathOnly) {
  EXPECT_TRUE(WeightDecayApplies("upper_decoder.net.0.weight", 3));
  EXPECT_TRUE(WeightDecayApplies("cpa.layers.0.attention.in_proj_weight", 2));
  EXPECT_TRUE(WeightDecayApplies("transformer.layers.0.ff1.weight", 2));
  EXPECT_FALSE(WeightDecayApplies("upper_decoder.net.0.bias", 1));
  EXPECT_FALSE(WeightDecayApplies("cpa.layers.0.norm1.weight", 1));
  // The modules MSAF's closed gate starves: Adam's L2 term would shrink
  // them by the learning rate every step.
  for (const char* name : {"msaf.gates.0.weight", "msaf.cross_attention.1.q.weight", "speech.net.0.weight",
                           "semantic.conv.weight", "text.embedding.weight", "phonemes.input.weight"}) {
    EXPECT_FALSE(WeightDecayApplies(name, 2)) << name;
  }
  EXPECT_FALSE(WeightDecayApplies("token_embedding.weight", 2));
  EXPECT_FALSE(WeightDecayApplies("style_query", 3));
}

TEST(TrainerOptionsTest, RejectsSourcesWithoutHeldOutData) {
  TrainOptions options;
  options.data.motion_npz = "clip.npz";
  options.data.audio = "clip.wav";
  options.data.train_fraction = 1.0;
  options.out_dir = testing::MakeTempDir("trainer_options");
  EXPECT_THAT(RunTraining(options), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("train_fraction")));
  options.data.train_fraction = 0.8;
  options.data.audio.clear();
  EXPECT_THAT(RunTraining(options), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio")));
}

}  // namespace
}  // namespace persona::train
