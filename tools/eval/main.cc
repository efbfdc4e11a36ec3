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
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "core/model/torch_runtime.h"
#include "core/train/evaluator.h"
#include "core/util/command_line.h"
#include "tools/common/data_flags.h"

ABSL_FLAG(std::string, model, "", "Model directory (config.json + model.safetensors)");
ABSL_FLAG(double, held_out_end, 1.0,
          "End of the held-out range of each split clip: [train_fraction, held_out_end) is evaluated "
          "(below 1: a validation split that leaves the tail untouched)");
ABSL_FLAG(std::string, fgd_model, "",
          "Model directory whose RVQ-VAE encoder gives the FGD features (default: --model's own). FGDs of two "
          "models compare only through one encoder");
ABSL_FLAG(std::string, decoding, "",
          "Override the model's decoding settings for the generation runs, e.g. remask_random=1,steps=12 "
          "(config.json's generation keys)");
ABSL_FLAG(std::string, train_split, "train", "Split of --data the model was trained on");
ABSL_FLAG(std::string, eval_split, "test", "Split of --data to evaluate (with --train_fraction=1)");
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
  persona::ParseProjectCommandLine(argc, argv,
      "persona-eval --model=DIR (--data=DIR | --motion=NPZ --audio=WAV) [--out=DIR] [flags]");
  persona::train::EvalOptions options;
  options.model_dir = absl::GetFlag(FLAGS_model);
  if (options.model_dir.empty()) {
    std::fprintf(stderr, "persona-eval: --model is required\n");
    return EXIT_FAILURE;
  }
  absl::StatusOr<persona::train::DataSource> data = persona::tools::DataSourceFromFlags();
  if (!data.ok()) {
    std::fprintf(stderr, "persona-eval: %s\n", std::string(data.status().message()).c_str());
    return EXIT_FAILURE;
  }
  options.data = *std::move(data);
  options.data.held_out_end_fraction = absl::GetFlag(FLAGS_held_out_end);
  options.decoding_overrides = absl::GetFlag(FLAGS_decoding);
  options.fgd_model_dir = absl::GetFlag(FLAGS_fgd_model);
  options.data.train_split = absl::GetFlag(FLAGS_train_split);
  options.data.eval_split = absl::GetFlag(FLAGS_eval_split);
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
