// The persona-train and persona-eval executables end to end on a generated
// BEAT2-layout dataset: flags, a stop and --resume, the run directory, the
// evaluation table and its files, and errors for bad flags.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>

#include <nlohmann/json.hpp>

#include "absl/strings/str_split.h"
#include "absl/time/time.h"
#include "core/data/synthetic_dataset.h"
#include "core/util/file_io.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"
#include "tests/testing/subprocess.h"

namespace persona {
namespace {

namespace fs = std::filesystem;
using ::persona::testing::IsOk;
using ::testing::HasSubstr;

int CountLines(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return -1;
  return static_cast<int>(std::count(text->begin(), text->end(), '\n'));
}

class TrainEvalToolsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = testing::MakeTempDir("train_eval_tools");
    data::SyntheticDatasetOptions data;
    data.num_speakers = 2;
    data.clips_per_speaker = 3;
    ASSERT_THAT(data::WriteSyntheticBeat2Dataset(root_ + "/beat2", data), IsOk());
  }
  testing::CommandResult Train(std::vector<std::string> extra) {
    std::vector<std::string> argv = {testing::BinaryDir() + "/persona-train", "--data=" + root_ + "/beat2",
                                     "--out=" + root_ + "/run", "--stage1_steps=3", "--stage2_steps=3",
                                     "--batch=4", "--threads=1", "--checkpoint_every=0", "--seed=5"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return testing::RunCommand(argv, absl::Minutes(5));
  }
  std::string root_;
};

TEST_F(TrainEvalToolsTest, TrainStopResumeThenEvaluate) {
  testing::CommandResult stopped = Train({"--stop_after_step=4"});
  ASSERT_EQ(stopped.exit_code, 0) << stopped.stderr_text;
  EXPECT_THAT(stopped.stderr_text, HasSubstr("stopped after step 4"));
  EXPECT_FALSE(fs::exists(root_ + "/run/model/model.safetensors"));

  // Decoding settings are not part of what a resume must match: they only
  // set the exported model's defaults.
  testing::CommandResult resumed = Train({"--resume", "--decoding=steps=5", "--stop_after_step", "100"});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.stderr_text;
  EXPECT_THAT(resumed.stderr_text, HasSubstr("model written to"));
  EXPECT_THAT(resumed.stderr_text, HasSubstr("[stage 2 CMT+SRT] 3/3"));
  EXPECT_EQ(CountLines(root_ + "/run/train_log.csv"), 1 + 6);
  for (const char* file : {"run_config.json", "model/config.json", "model/model.safetensors", "model/MODEL_CARD.md"}) {
    EXPECT_TRUE(fs::exists(root_ + "/run/" + file)) << file;
  }
  absl::StatusOr<std::string> config = ReadFileToString(root_ + "/run/model/config.json");
  ASSERT_THAT(config, IsOk());
  EXPECT_THAT(*config, HasSubstr("\"steps\": 5"));
  // The card's command reproduces the model: without the flags that only
  // interrupted and resumed it (exact resume gives the same numbers).
  absl::StatusOr<std::string> card = ReadFileToString(root_ + "/run/model/MODEL_CARD.md");
  ASSERT_THAT(card, IsOk());
  const size_t command_at = card->find("Command:\n\n    ");
  ASSERT_NE(command_at, std::string::npos);
  const std::string command = card->substr(command_at, card->find('\n', command_at + 14) - command_at);
  EXPECT_THAT(command, HasSubstr("--decoding=steps=5"));
  EXPECT_THAT(command, HasSubstr("--stage2_steps="));
  EXPECT_THAT(command, ::testing::Not(HasSubstr("resume")));
  EXPECT_THAT(command, ::testing::Not(HasSubstr("stop_after_step")));
  EXPECT_THAT(command, ::testing::Not(HasSubstr(" 100"))) << "the separate value of --stop_after_step";

  testing::CommandResult eval = testing::RunCommand(
      {testing::BinaryDir() + "/persona-eval", "--model=" + root_ + "/run/model", "--data=" + root_ + "/beat2",
       "--out=" + root_ + "/eval", "--train_log=" + root_ + "/run/train_log.csv", "--runs=1", "--threads=1",
       "--decoding=remask_random=1"},
      absl::Minutes(5));
  ASSERT_EQ(eval.exit_code, 0) << eval.stderr_text;
  EXPECT_THAT(eval.stdout_text, HasSubstr("remask_random=1,"));
  EXPECT_THAT(eval.stdout_text, ::testing::ContainsRegex("Generation decoding: [^\n]* \\(overridden\\)"));
  EXPECT_THAT(eval.stdout_text, HasSubstr("steps=5,"));
  EXPECT_THAT(eval.stdout_text, HasSubstr("| baseline: mean pose |"));
  EXPECT_THAT(eval.stdout_text, HasSubstr("Disentanglement probe"));
  for (const char* file : {"eval.md", "eval.csv", "eval.json", "part_errors.png", "training_curves.png"}) {
    EXPECT_TRUE(fs::exists(root_ + "/eval/" + file)) << file;
  }
}

// The mean pose's FGD (no sampling in it) through the evaluated model's own
// encoder, through the same model named by --fgd_model, and through another
// model's: the first two agree, the third is another latent space.
TEST_F(TrainEvalToolsTest, FgdThroughAFixedEncoderComparesModels) {
  ASSERT_EQ(Train({}).exit_code, 0);
  ASSERT_EQ(Train({"--out=" + root_ + "/other", "--seed=6"}).exit_code, 0);
  auto mean_pose_fgd = [&](const std::string& name, const std::vector<std::string>& extra) -> double {
    std::vector<std::string> argv = {testing::BinaryDir() + "/persona-eval", "--model=" + root_ + "/run/model",
                                     "--data=" + root_ + "/beat2", "--out=" + root_ + "/" + name, "--runs=1",
                                     "--threads=1"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    testing::CommandResult eval = testing::RunCommand(argv, absl::Minutes(5));
    EXPECT_EQ(eval.exit_code, 0) << eval.stderr_text;
    absl::StatusOr<std::string> text = ReadFileToString(root_ + "/" + name + "/eval.json");
    if (!text.ok()) return -1;
    const nlohmann::json parsed = nlohmann::json::parse(*text);
    EXPECT_THAT(parsed["notes"].dump(), HasSubstr(extra.empty() ? "FGD encoder: the evaluated model's own"
                                                                : "FGD encoder: the RVQ-VAE of "));
    return parsed["rows"]["baseline: mean pose"]["fgd"]["mean"].get<double>();
  };
  const double own = mean_pose_fgd("own", {});
  const double same = mean_pose_fgd("same", {"--fgd_model=" + root_ + "/run/model"});
  const double other = mean_pose_fgd("other", {"--fgd_model=" + root_ + "/other/model"});
  EXPECT_GT(own, 0);
  EXPECT_NEAR(same, own, 1e-6 * own);
  EXPECT_GT(std::abs(other - own), 1e-3 * own);

  testing::CommandResult missing = testing::RunCommand(
      {testing::BinaryDir() + "/persona-eval", "--model=" + root_ + "/run/model", "--data=" + root_ + "/beat2",
       "--fgd_model=" + root_ + "/nowhere", "--runs=1", "--threads=1"},
      absl::Minutes(5));
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_THAT(missing.stderr_text, HasSubstr("FGD encoder model"));
}

TEST_F(TrainEvalToolsTest, BadFlagsFailWithAMessage) {
  testing::CommandResult no_out = testing::RunCommand(
      {testing::BinaryDir() + "/persona-train", "--data=" + root_ + "/beat2"}, absl::Minutes(1));
  EXPECT_NE(no_out.exit_code, 0);
  EXPECT_THAT(no_out.stderr_text, HasSubstr("output directory"));
  testing::CommandResult bad_preset = Train({"--preset=huge"});
  EXPECT_NE(bad_preset.exit_code, 0);
  EXPECT_THAT(bad_preset.stderr_text, HasSubstr("unknown model preset"));
  testing::CommandResult bad_decoding = Train({"--decoding=temprature=2"});
  EXPECT_NE(bad_decoding.exit_code, 0);
  EXPECT_THAT(bad_decoding.stderr_text, HasSubstr("unknown setting 'temprature'"));
  testing::CommandResult no_model =
      testing::RunCommand({testing::BinaryDir() + "/persona-eval", "--data=" + root_ + "/beat2"}, absl::Minutes(1));
  EXPECT_NE(no_model.exit_code, 0);
  EXPECT_THAT(no_model.stderr_text, HasSubstr("--model"));
}

}  // namespace
}  // namespace persona
