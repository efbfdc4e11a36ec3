// persona-train: trains a PersonaGest model on BEAT2 data and exports a
// model directory persona-server loads (docs/training.md).
//
//   persona-train --motion=clip.npz --audio=clip.wav --train_fraction=0.8
//       --stats=DIR --preset=small --out=runs/default
//   persona-train --data=BEAT2_DIR --preset=paper --device=cuda:0 --out=runs/paper
//   persona-train ... --resume        (continue from the newest checkpoint)
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "core/model/torch_runtime.h"
#include "core/train/progress.h"
#include "core/train/trainer.h"
#include "core/util/command_line.h"
#include "tools/common/data_flags.h"

ABSL_FLAG(std::string, stats, "",
          "Directory with beatx_2_330_{mean,std}.npy and beatx_2_trans_{mean,std}.npy (default: statistics of the "
          "training data)");
ABSL_FLAG(std::string, preset, "small", "Model size: small or paper");
ABSL_FLAG(std::string, name, "", "Model name (default persona-<preset>)");
ABSL_FLAG(int64_t, stage1_steps, 20000, "RVQ-VAE training steps");
ABSL_FLAG(int64_t, stage2_steps, 20000, "CMT + SRT training steps");
ABSL_FLAG(int, batch, 128, "Windows per batch");
ABSL_FLAG(int, window_stride, 20, "Frames between training windows");
ABSL_FLAG(double, stage1_lr, 2e-4, "RVQ-VAE learning rate");
ABSL_FLAG(double, cmt_lr, 2e-4, "Content Masked Transformer learning rate");
ABSL_FLAG(double, srt_lr, 8e-4, "Style Residual Transformer learning rate");
ABSL_FLAG(double, commit_weight, 0.02, "Weight of the commitment loss");
ABSL_FLAG(double, contrastive_weight, 0.1,
          "Weight of the InfoNCE loss on style latents (multi-speaker data; the paper's is 1)");
ABSL_FLAG(double, mask_continuation_share, 0.0,
          "Share of CMT training samples masked as the continuation of a known prefix, as the sliding "
          "windows decode (0 = the paper's masking only)");
ABSL_FLAG(std::string, face_path, "",
          "Generated faces from 'tokens' (the paper) or 'speech' (a regressor from the speech features); "
          "default the preset's");
ABSL_FLAG(double, text_dropout, 0.5, "Share of stage-1 windows trained without their transcript's words");
ABSL_FLAG(double, acceleration_weight, 0.0,
          "Weight of the L1 acceleration loss in stage 1 (not in the paper; 0 = off)");
ABSL_FLAG(uint64_t, seed, 1, "Random seed (model init, data order, masking, dropout)");
ABSL_FLAG(int, threads, 0, "libtorch intra-op threads (0 = all cores)");
ABSL_FLAG(int, blas_threads, 1,
          "BLAS threads (-1 = same as --threads); 1 is fastest here: OpenBLAS threads spin against libtorch's");
ABSL_FLAG(std::string, device, "cpu", "cpu or cuda:N");
ABSL_FLAG(std::string, out, "", "Run directory: run_config.json, train_log.csv, checkpoints/, model/");
ABSL_FLAG(int64_t, checkpoint_every, 1000, "Write a checkpoint every N steps (0 = never)");
ABSL_FLAG(int, keep_checkpoints, 2, "Checkpoints kept in <out>/checkpoints");
ABSL_FLAG(bool, resume, false, "Resume from the newest checkpoint in --out");
ABSL_FLAG(std::string, resume_from, "", "Resume from this checkpoint file");
ABSL_FLAG(std::string, cmt_speech, "",
          "Speech input of the CMTs: rvq_encoder (the RVQ-VAE's, frozen; the paper's with Whisper) or own_encoder "
          "(their own conv encoder, trained in stage 2); default: the preset's (small: own_encoder, paper: "
          "rvq_encoder)");
ABSL_FLAG(std::string, stage1_from, "",
          "Skip stage 1: take the RVQ-VAE of this training checkpoint or exported model.safetensors (same preset and "
          "normalisation) and train stage 2 on it");
ABSL_FLAG(int64_t, stop_after_step, 0, "Checkpoint and stop after this global step (0 = train to the end)");
ABSL_FLAG(std::string, decoding, "",
          "The exported model's default decoding settings over the preset's, e.g. remask_random=1 "
          "(config.json's generation keys; scripts/tune_decoding.sh chooses them)");
ABSL_FLAG(std::string, whisper_weights, "",
          "Converted Whisper-base encoder safetensors: use the whisper_base speech encoder, frozen");
ABSL_FLAG(bool, progress, true, "Show a progress bar on stderr");

namespace {

// The command that reproduces the run: resuming gives the uninterrupted
// run's numbers exactly, so the flags that only interrupt or resume it are
// left out, in every spelling absl accepts (-flag or --flag, =value or a
// separate value).
std::string CommandLine(int argc, char** argv) {
  std::vector<std::string> parts;
  for (int i = 0; i < argc; ++i) {
    absl::string_view arg = argv[i];
    absl::string_view name = arg;
    if (!absl::ConsumePrefix(&name, "--")) absl::ConsumePrefix(&name, "-");
    const absl::string_view flag = name.substr(0, name.find('='));
    const bool has_value = flag.size() < name.size();
    if (i > 0 && (flag == "resume" || flag == "noresume")) continue;
    if (i > 0 && (flag == "resume_from" || flag == "stop_after_step")) {
      if (!has_value) ++i;  // Its value is the next argument.
      continue;
    }
    parts.emplace_back(arg);
  }
  return absl::StrJoin(parts, " ");
}

}  // namespace

int main(int argc, char** argv) {
  persona::ParseProjectCommandLine(argc, argv,
      "persona-train (--data=DIR | --motion=NPZ --audio=WAV) --out=DIR [--preset=small|paper] [flags]");
  using persona::train::TrainOptions;
  TrainOptions options;
  options.command_line = CommandLine(argc, argv);
  absl::StatusOr<persona::train::DataSource> data = persona::tools::DataSourceFromFlags();
  if (!data.ok()) {
    std::fprintf(stderr, "persona-train: %s\n", std::string(data.status().message()).c_str());
    return EXIT_FAILURE;
  }
  options.data = *std::move(data);
  options.stats_dir = absl::GetFlag(FLAGS_stats);
  options.preset = absl::GetFlag(FLAGS_preset);
  options.model_name = absl::GetFlag(FLAGS_name);
  options.stage1_steps = absl::GetFlag(FLAGS_stage1_steps);
  options.stage2_steps = absl::GetFlag(FLAGS_stage2_steps);
  options.batch = absl::GetFlag(FLAGS_batch);
  options.window_stride = absl::GetFlag(FLAGS_window_stride);
  options.stage1_lr = absl::GetFlag(FLAGS_stage1_lr);
  options.cmt_lr = absl::GetFlag(FLAGS_cmt_lr);
  options.srt_lr = absl::GetFlag(FLAGS_srt_lr);
  options.commit_weight = absl::GetFlag(FLAGS_commit_weight);
  options.contrastive_weight = absl::GetFlag(FLAGS_contrastive_weight);
  options.mask_continuation_share = absl::GetFlag(FLAGS_mask_continuation_share);
  options.acceleration_weight = absl::GetFlag(FLAGS_acceleration_weight);
  options.face_path = absl::GetFlag(FLAGS_face_path);
  options.text_dropout = absl::GetFlag(FLAGS_text_dropout);
  options.seed = absl::GetFlag(FLAGS_seed);
  options.device = absl::GetFlag(FLAGS_device);
  options.out_dir = absl::GetFlag(FLAGS_out);
  options.checkpoint_every = absl::GetFlag(FLAGS_checkpoint_every);
  options.keep_checkpoints = absl::GetFlag(FLAGS_keep_checkpoints);
  options.resume = absl::GetFlag(FLAGS_resume);
  options.resume_from = absl::GetFlag(FLAGS_resume_from);
  options.stage1_from = absl::GetFlag(FLAGS_stage1_from);
  options.cmt_speech = absl::GetFlag(FLAGS_cmt_speech);
  options.stop_after_step = absl::GetFlag(FLAGS_stop_after_step);
  options.whisper_weights = absl::GetFlag(FLAGS_whisper_weights);
  options.decoding_overrides = absl::GetFlag(FLAGS_decoding);
  options.progress = absl::GetFlag(FLAGS_progress);

  const int threads = absl::GetFlag(FLAGS_threads) > 0 ? absl::GetFlag(FLAGS_threads)
                                                       : static_cast<int>(std::thread::hardware_concurrency());
  if (absl::Status status = persona::model::ConfigureTorchRuntime(threads, absl::GetFlag(FLAGS_blas_threads));
      !status.ok()) {
    std::fprintf(stderr, "persona-train: %s\n", status.ToString().c_str());
    return EXIT_FAILURE;
  }
  absl::StatusOr<persona::train::TrainResult> result = persona::train::RunTraining(options);
  if (!result.ok()) {
    std::fprintf(stderr, "persona-train: %s\n", result.status().ToString().c_str());
    return EXIT_FAILURE;
  }
  for (const auto& loss : result->losses) {
    std::fprintf(stderr, "  loss %-32s %s  (%s)\n", loss.name.c_str(), loss.on ? "on " : "OFF", loss.reason.c_str());
  }
  if (!result->finished) {
    std::fprintf(stderr, "persona-train: stopped after step %lld (checkpoint in %s/checkpoints); resume with --resume\n",
                 static_cast<long long>(options.stop_after_step), options.out_dir.c_str());
    return EXIT_SUCCESS;
  }
  std::fprintf(stderr, "persona-train: model written to %s (this run %s, total %s)\n", result->model_dir.c_str(),
               persona::train::FormatDuration(result->wall_seconds).c_str(),
               persona::train::FormatDuration(result->total_seconds).c_str());
  return EXIT_SUCCESS;
}
