// persona-eval: the paper's objective metrics for a model directory on
// held-out BEAT2 data, against the ground truth and two trivial baselines
// (docs/training.md).
//
//   persona-eval --model=models/default --motion=clip.npz --audio=clip.wav
//       --train_fraction=0.8 --mean_vel=mean_vel_smplxflame_30.npy --out=eval/
//   persona-eval --model=runs/paper/model --data=BEAT2_DIR --out=eval/
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "core/model/torch_runtime.h"
#include "core/train/evaluator.h"

ABSL_FLAG(std::string, model, "", "Model directory (config.json + model.safetensors)");
ABSL_FLAG(std::string, data, "", "BEAT2 directory: trains the probe on --train_split, evaluates --eval_split");
ABSL_FLAG(std::string, motion, "", "One clip's BEAT2 motion npz (instead of --data)");
ABSL_FLAG(std::string, audio, "", "That clip's audio file");
ABSL_FLAG(std::string, textgrid, "", "That clip's TextGrid (optional)");
ABSL_FLAG(std::string, sem, "", "That clip's sem file (optional)");
ABSL_FLAG(double, train_fraction, -1,
          "Training share of each clip; the tail is evaluated (default 0.8 for one clip, 1 for --data)");
ABSL_FLAG(std::string, train_split, "train", "Split of --data the model was trained on");
ABSL_FLAG(std::string, eval_split, "test", "Split of --data to evaluate (with --train_fraction=1)");
ABSL_FLAG(std::string, speakers, "", "Comma-separated BEAT2 speaker ids to keep (default all)");
ABSL_FLAG(std::string, mean_vel, "",
          "BEAT2's mean_vel_smplxflame_30.npy for BC (default: the held-out truth's mean joint speed)");
ABSL_FLAG(std::string, out, "", "Directory for eval.md, eval.csv, eval.json and the PNG plots");
ABSL_FLAG(std::string, train_log, "", "persona-train's train_log.csv, plotted as training_curves.png");
ABSL_FLAG(int, runs, 5, "Seeded generation runs (mean and std)");
ABSL_FLAG(uint64_t, seed, 1, "Seed of the first generation run");
ABSL_FLAG(double, bc_threshold, 0.3, "BC velocity threshold (EMAGE utils/metric.py 0.3; emage_evaltools 0.1)");
ABSL_FLAG(bool, bc_zero_global_orient, false, "Zero the global orientation before BC (emage_evaltools)");
ABSL_FLAG(bool, update_model_card, false, "Write the results into the model's MODEL_CARD.md");
ABSL_FLAG(int, threads, 0, "libtorch intra-op threads (0 = all cores)");
ABSL_FLAG(std::string, device, "cpu", "cpu or cuda:N");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "persona-eval --model=DIR (--data=DIR | --motion=NPZ --audio=WAV) [--out=DIR] [flags]");
  absl::ParseCommandLine(argc, argv);
  persona::train::EvalOptions options;
  options.model_dir = absl::GetFlag(FLAGS_model);
  if (options.model_dir.empty()) {
    std::fprintf(stderr, "persona-eval: --model is required\n");
    return EXIT_FAILURE;
  }
  options.data.data_dir = absl::GetFlag(FLAGS_data);
  options.data.motion_npz = absl::GetFlag(FLAGS_motion);
  options.data.audio = absl::GetFlag(FLAGS_audio);
  options.data.textgrid = absl::GetFlag(FLAGS_textgrid);
  options.data.sem = absl::GetFlag(FLAGS_sem);
  const double fraction = absl::GetFlag(FLAGS_train_fraction);
  options.data.train_fraction = fraction > 0 ? fraction : (options.data.motion_npz.empty() ? 1.0 : 0.8);
  options.data.train_split = absl::GetFlag(FLAGS_train_split);
  options.data.eval_split = absl::GetFlag(FLAGS_eval_split);
  for (absl::string_view id : absl::StrSplit(absl::GetFlag(FLAGS_speakers), ',', absl::SkipEmpty())) {
    int speaker = 0;
    if (!absl::SimpleAtoi(id, &speaker)) {
      std::fprintf(stderr, "persona-eval: --speakers: '%s' is not a speaker id\n", std::string(id).c_str());
      return EXIT_FAILURE;
    }
    options.data.speakers.push_back(speaker);
  }
  options.mean_velocity = absl::GetFlag(FLAGS_mean_vel);
  options.out_dir = absl::GetFlag(FLAGS_out);
  options.train_log = absl::GetFlag(FLAGS_train_log);
  options.generation_runs = absl::GetFlag(FLAGS_runs);
  options.seed = absl::GetFlag(FLAGS_seed);
  options.bc.velocity_threshold = absl::GetFlag(FLAGS_bc_threshold);
  options.bc.zero_global_orient = absl::GetFlag(FLAGS_bc_zero_global_orient);
  options.update_model_card = absl::GetFlag(FLAGS_update_model_card);
  options.device = absl::GetFlag(FLAGS_device);

  const int threads = absl::GetFlag(FLAGS_threads) > 0 ? absl::GetFlag(FLAGS_threads)
                                                       : static_cast<int>(std::thread::hardware_concurrency());
  if (absl::Status status = persona::model::ConfigureTorchRuntime(threads, 1); !status.ok()) {
    std::fprintf(stderr, "persona-eval: %s\n", status.ToString().c_str());
    return EXIT_FAILURE;
  }
  absl::StatusOr<persona::train::EvalReport> report = persona::train::RunEvaluation(options);
  if (!report.ok()) {
    std::fprintf(stderr, "persona-eval: %s\n", report.status().ToString().c_str());
    return EXIT_FAILURE;
  }
  std::printf("%s", report->Markdown().c_str());
  return EXIT_SUCCESS;
}
