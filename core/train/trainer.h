// persona-train's engine: trains a PersonaGest model in the paper's two
// stages (docs/training.md) and exports a model directory the server loads.
//
//   stage 1  the RVQ-VAE: geodesic + L1 reconstruction, L1 velocity,
//            commitment, and where the data allows multi-label semantic BCE
//            (psi), InfoNCE on style latents and phoneme CE on content
//            latents; Adam (wd 1e-4, betas 0.9/0.99), lr 2e-4, clip 1.0.
//   stage 2  RVQ-VAE frozen; per part a Content Masked Transformer (lr 2e-4,
//            x0.1 at 70 %, CFG dropout 0.2, semantic-aware masking) and per
//            body part a Style Residual Transformer (lr 8e-4, x0.1 at 2/3,
//            CFG dropout 0.1, a 25-50 % style prefix of a same-speaker
//            reference window).
//   export   each speaker's default style and betas, then config.json +
//            model.safetensors + MODEL_CARD.md.
//
// Runs are seeded and resumable exactly from their checkpoints (every
// random generator, the Adam moments, the EMA codebook statistics and the
// data order are saved). Torch-free header; RunTraining blocks the calling
// thread, and libtorch errors become absl::Status.
#ifndef PERSONA_CORE_TRAIN_TRAINER_H_
#define PERSONA_CORE_TRAIN_TRAINER_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/train/training_set.h"

namespace persona::train {

// Every knob of a run, with the paper's values as defaults. Serialised into
// <out>/run_config.json. A value type.
struct TrainOptions {
  DataSource data;
  std::string stats_dir;  // BEAT2 normalisation npy files; empty = from the data.
  std::string preset = "small";
  std::string model_name;  // Default: the preset's name.
  std::string out_dir;
  std::string device = "cpu";  // "cpu" or "cuda:N".
  uint64_t seed = 1;

  int64_t stage1_steps = 20000;  // Paper: 20K iterations.
  int64_t stage2_steps = 20000;
  int batch = 128;               // Paper: 128.
  int window_stride = 20;        // 128-frame windows every 20 frames.

  double stage1_lr = 2e-4;
  double cmt_lr = 2e-4;
  double srt_lr = 8e-4;
  // Adam's (L2) weight decay, on weight matrices only: biases, norm gains,
  // embeddings and the modules fed only through the speech path (speech
  // encoders, text, psi, MSAF, phoneme predictor) are exempt. Under Adam an
  // L2 term on a parameter with almost no gradient shrinks it by the
  // learning rate every step, which silenced MSAF's gated branch.
  double weight_decay = 1e-4;
  double beta1 = 0.9;
  double beta2 = 0.99;
  double grad_clip = 1.0;
  double cmt_decay_at = 0.7;      // Fraction of stage 2 where the CMT lr drops.
  double srt_decay_at = 2.0 / 3;  // ... and the SRT lr.
  double lr_decay = 0.1;

  // Stage-1 loss weights (the paper sums every term with weight 1; the
  // commitment weight is MoMask's).
  double rec_weight = 1.0;
  double velocity_weight = 1.0;
  // Not in the paper: L1 of second differences (losses.h). 0 = off.
  double acceleration_weight = 0.0;
  double commit_weight = 0.02;
  double semantic_weight = 1.0;
  // The paper's 1 stalls reconstruction on mixed sources (docs/training.md,
  // "Six speakers"): the term is solved at once and keeps pulling the latents.
  double contrastive_weight = 0.1;
  double contrastive_temperature = 0.1;
  double phoneme_weight = 1.0;

  double mask_random_share = 0.2;    // r of the semantic-aware masking.
  // Share of CMT samples masked as a continuation of a known prefix
  // (SemanticAwareMask); 0 = the paper's masking only.
  double mask_continuation_share = 0.0;
  double style_prefix_min = 0.25;    // Style prefix share of the reference.
  double style_prefix_max = 0.5;

  int64_t checkpoint_every = 1000;   // Global steps; 0 = only at the end.
  int keep_checkpoints = 2;
  bool resume = false;               // From the newest checkpoint in out_dir ...
  std::string resume_from;           // ... or this file.
  int64_t stop_after_step = 0;       // Stop (after a checkpoint) at this global step; 0 = run to the end.

  // A training checkpoint or an exported model.safetensors whose RVQ-VAE
  // (tokenizer, speech encoder, psi) replaces stage 1: stage 2 trains on it
  // from global step stage1_steps. The file's preset and normalisation
  // statistics must be this run's.
  std::string stage1_from;
  std::string cmt_speech;  // model::ModelConfig::cmt_speech; empty = the preset's.
  std::string face_path;   // model::ModelConfig::face_path; empty = the preset's.
  // The speech-driven face path's loss (stage 2): L1 of the normalised face
  // features, the jaw's 6 dims weighted by jaw_weight, plus velocity_weight
  // times the L1 of their frame differences.
  double face_jaw_weight = 5.0;
  // Share of stage-1 windows trained without their words (id 0, "no word"):
  // clients need not send a transcript, and psi must not lean on the
  // words of the training speech alone.
  double text_dropout = 0.5;
  std::string whisper_weights;  // Converted Whisper-base safetensors: use and freeze that encoder.
  // "key=value,..." over the preset's decoding settings, written into the
  // exported config.json as the model's defaults (model::ApplyDecodingOverrides).
  std::string decoding_overrides;
  bool progress = true;         // Progress bar on stderr.
  std::string command_line;     // Recorded in the run config and model card.
};

// One logged step: the CSV columns it fills. A value type.
struct StepLog {
  int stage = 1;
  int64_t step = 0;         // Within the stage, from 1.
  int64_t global_step = 0;  // From 1 over both stages.
  double elapsed_seconds = 0;
  std::map<std::string, double> values;  // Column -> value; absent = not computed.
};

// The switch of one loss and why. A value type.
struct LossSwitch {
  std::string name;
  bool on = false;
  std::string reason;
};

struct TrainResult {
  std::string model_dir;            // Empty when the run stopped early.
  bool finished = false;
  int64_t resumed_from_step = 0;    // 0 = fresh start.
  double wall_seconds = 0;          // Of this invocation.
  double total_seconds = 0;         // Over all invocations of the run.
  std::vector<StepLog> steps;       // Steps run by this invocation.
  std::vector<LossSwitch> losses;
};

// The CSV columns of <out>/train_log.csv, in order.
const std::vector<std::string>& TrainLogColumns();

// TrainOptions::weight_decay's scope: whether it applies to the parameter at
// `name` (its path inside the RVQ-VAE, a CMT or an SRT, e.g.
// "msaf.gates.0.weight") with `dims` dimensions. Not to biases and norm
// gains (dims < 2), embeddings and learned queries, nor to the RVQ-VAE
// modules fed only through the speech path.
bool WeightDecayApplies(const std::string& name, int64_t dims);

// Trains (or resumes) the run in options.out_dir. INVALID_ARGUMENT for bad
// options or data; FAILED_PRECONDITION when resuming with options that
// differ from the checkpoint's; INTERNAL for libtorch failures.
absl::StatusOr<TrainResult> RunTraining(const TrainOptions& options);

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_TRAINER_H_
