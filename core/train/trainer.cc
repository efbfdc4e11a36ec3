// The training loops. This file is the libtorch boundary of persona-train:
// exceptions from libtorch are caught in RunTraining and become
// absl::Status.
#include "core/train/trainer.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/audio/features.h"
#include "core/model/checkpoint.h"
#include "core/model/generation.h"
#include "core/model/nn/persona_net.h"
#include "core/model/torch_device.h"
#include "core/motion/smplx_layout.h"
#include "core/train/losses.h"
#include "core/train/progress.h"
#include "core/train/train_checkpoint.h"
#include "core/util/file_io.h"
#include "core/util/log.h"
#include "core/util/status_macros.h"
#include "core/util/version.h"

namespace persona::train {
namespace {

namespace fs = std::filesystem;
using model::nn::PersonaNet;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr char kCheckpointDir[] = "checkpoints";
constexpr char kLogFile[] = "train_log.csv";
constexpr char kRunConfigFile[] = "run_config.json";
constexpr char kModelDir[] = "model";
constexpr int kCheckpointFormatVersion = 1;
constexpr int kCacheChunk = 32;  // Windows per frozen-RVQ pass when caching tokens.
constexpr uint64_t kTrainerSeedSalt = 0x5eed0f7a1e5ULL;
// Which parameters weight decay applies to (TrainOptions::weight_decay).
constexpr char kWeightDecayScope[] = "weight matrices outside the speech path";
// Parameter name prefixes (RVQ-VAE modules) exempt from weight decay: they
// learn only through the speech path.
constexpr const char* kUndecayedModules[] = {"speech.", "speech_whisper.", "text.", "semantic.", "msaf.", "phonemes."};

}  // namespace

bool WeightDecayApplies(const std::string& name, int64_t dims) {
  if (dims < 2) return false;  // Biases, norm gains, gates' scalars.
  if (name.find("embed") != std::string::npos || name.find("query") != std::string::npos) return false;
  for (const char* prefix : kUndecayedModules) {
    if (name.rfind(prefix, 0) == 0) return false;
  }
  return true;
}

namespace {

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string Cell(double value) { return absl::StrFormat("%.9g", value); }

// The steps of a training log written by RecordStep; empty cells are values
// a step did not compute.
absl::StatusOr<std::vector<StepLog>> ReadStepLogs(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(CsvTable table, ReadCsv(path));
  std::vector<StepLog> steps;
  for (const auto& row : table.rows) {
    StepLog log;
    bool parsed = absl::SimpleAtoi(row.at("stage"), &log.stage) && absl::SimpleAtoi(row.at("step"), &log.step) &&
                  absl::SimpleAtoi(row.at("global_step"), &log.global_step) &&
                  absl::SimpleAtod(row.at("elapsed_s"), &log.elapsed_seconds);
    for (const auto& [column, cell] : row) {
      if (cell.empty() || column == "stage" || column == "step" || column == "global_step" || column == "elapsed_s") {
        continue;
      }
      parsed = parsed && absl::SimpleAtod(cell, &log.values[column]);
    }
    if (!parsed) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": row ", steps.size() + 1, " is not a training step"));
    }
    steps.push_back(std::move(log));
  }
  return steps;
}

// The epoch-wise shuffled window order of one stage; its whole state is
// (order, cursor, epoch), saved in checkpoints.
class WindowSampler {
 public:
  explicit WindowSampler(int64_t num_windows) : num_windows_(num_windows) {}

  std::vector<int64_t> Next(int batch, at::Generator& generator) {
    std::vector<int64_t> result;
    while (static_cast<int>(result.size()) < batch) {
      if (cursor_ >= static_cast<int64_t>(order_.size())) {
        auto permutation = torch::randperm(num_windows_, generator, torch::kLong);
        order_.assign(permutation.data_ptr<int64_t>(), permutation.data_ptr<int64_t>() + num_windows_);
        cursor_ = 0;
        ++epoch_;
      }
      result.push_back(order_[cursor_++]);
    }
    return result;
  }

  json State() const { return {{"cursor", cursor_}, {"epoch", epoch_}}; }
  const std::vector<int64_t>& order() const { return order_; }
  void Restore(const json& state, std::vector<int64_t> order) {
    cursor_ = state.at("cursor").get<int64_t>();
    epoch_ = state.at("epoch").get<int64_t>();
    order_ = std::move(order);
  }

 private:
  int64_t num_windows_;
  std::vector<int64_t> order_;
  int64_t cursor_ = 0;
  int64_t epoch_ = 0;
};

// One stage-1 batch on the training device.
struct Stage1Batch {
  torch::Tensor features;     // (B, W, 421) normalised
  torch::Tensor audio;        // (B, W, 82)
  torch::Tensor mel;          // (B, M, 80) or undefined
  torch::Tensor words;        // (B, W) or undefined (no transcripts anywhere)
  torch::Tensor intensity;    // (B, T') or undefined (no sem files anywhere)
  torch::Tensor sem_targets;  // (B, T', K)
  torch::Tensor sem_valid;    // (B, T') bool
  torch::Tensor phones;       // (B, T') long, -1 = none
  torch::Tensor speakers;     // (B) long
  torch::Tensor part_known;   // (B, kNumBodyParts) float: 1 where the source captured the part
};

// Frozen-RVQ outputs of every training window, computed once for stage 2.
struct TokenCache {
  std::vector<torch::Tensor> tokens;      // Per part (N, T', Q_p), device.
  std::vector<torch::Tensor> cpu_tokens;  // The same on the CPU (reference spans).
  torch::Tensor speech;                   // (N, T', code_dim) e_a, when the CMTs read it
  torch::Tensor semantic_score;           // (N, T')
  torch::Tensor speakers;                 // (N)
};

// The CMTs' speech input the run builds: the flag, else the preset's.
std::string EffectiveCmtSpeech(const TrainOptions& o) {
  if (!o.cmt_speech.empty()) return o.cmt_speech;
  absl::StatusOr<model::ModelConfig> preset = model::PresetConfig(o.preset);
  return preset.ok() ? preset->cmt_speech : std::string();
}

// The face path the run builds: the flag, else the preset's.
std::string EffectiveFacePath(const TrainOptions& o) {
  if (!o.face_path.empty()) return o.face_path;
  absl::StatusOr<model::ModelConfig> preset = model::PresetConfig(o.preset);
  return preset.ok() ? preset->face_path : std::string();
}

// The values that fingerprint keys added since a checkpoint was written had
// when it was: every earlier run trained stage 1 itself and its CMTs read
// the RVQ-VAE's speech encoder.
const std::map<std::string, json>& OlderCheckpointDefaults() {
  static const auto* defaults = new std::map<std::string, json>{
      {"stage1_from", ""},
      {"cmt_speech", model::kCmtSpeechRvqEncoder},
      {"acceleration_weight", 0.0},
      {"weight_decay_scope", "all parameters"},
      {"face_path", model::kFacePathTokens},
      {"face_jaw_weight", 5.0},
      {"text_dropout", 0.0}};
  return *defaults;
}

json OptionsFingerprint(const TrainOptions& o) {
  // Everything that changes the numbers a run produces (not where it
  // writes, how often it checkpoints or whether it shows a bar).
  return {{"data_dir", o.data.data_dir},
          {"motion_npz", o.data.motion_npz},
          {"audio", o.data.audio},
          {"textgrid", o.data.textgrid},
          {"sem", o.data.sem},
          {"train_fraction", o.data.train_fraction},
          {"train_split", o.data.train_split},
          {"speakers", o.data.speakers},
          {"max_clips", o.data.max_clips},
          {"stats_dir", o.stats_dir},
          {"preset", o.preset},
          {"seed", o.seed},
          {"stage1_steps", o.stage1_steps},
          {"stage2_steps", o.stage2_steps},
          {"batch", o.batch},
          {"window_stride", o.window_stride},
          {"stage1_lr", o.stage1_lr},
          {"cmt_lr", o.cmt_lr},
          {"srt_lr", o.srt_lr},
          {"weight_decay", o.weight_decay},
          {"beta1", o.beta1},
          {"beta2", o.beta2},
          {"grad_clip", o.grad_clip},
          {"cmt_decay_at", o.cmt_decay_at},
          {"srt_decay_at", o.srt_decay_at},
          {"lr_decay", o.lr_decay},
          {"rec_weight", o.rec_weight},
          {"velocity_weight", o.velocity_weight},
          {"acceleration_weight", o.acceleration_weight},
          {"weight_decay_scope", kWeightDecayScope},
          {"commit_weight", o.commit_weight},
          {"semantic_weight", o.semantic_weight},
          {"contrastive_weight", o.contrastive_weight},
          {"contrastive_temperature", o.contrastive_temperature},
          {"phoneme_weight", o.phoneme_weight},
          {"mask_random_share", o.mask_random_share},
          {"mask_continuation_share", o.mask_continuation_share},
          {"style_prefix_min", o.style_prefix_min},
          {"style_prefix_max", o.style_prefix_max},
          {"whisper_weights", o.whisper_weights},
          {"stage1_from", o.stage1_from},
          {"cmt_speech", EffectiveCmtSpeech(o)},
          {"face_path", EffectiveFacePath(o)},
          {"face_jaw_weight", o.face_jaw_weight},
          {"text_dropout", o.text_dropout}};
}

absl::Status ValidateOptions(const TrainOptions& o) {
  PERSONA_RETURN_IF_ERROR(o.data.Validate());
  if (o.out_dir.empty()) return absl::InvalidArgumentError("an output directory is required");
  model::DecodingOptions decoding;
  PERSONA_RETURN_IF_ERROR(model::ApplyDecodingOverrides(o.decoding_overrides, &decoding));
  if (o.stage1_steps < 1 || o.stage2_steps < 1) return absl::InvalidArgumentError("both stages need >= 1 step");
  if (o.batch < 2) return absl::InvalidArgumentError("batch must be >= 2");
  if (o.checkpoint_every < 0 || o.stop_after_step < 0) {
    return absl::InvalidArgumentError("checkpoint_every and stop_after_step must be >= 0");
  }
  if (!(o.style_prefix_min > 0 && o.style_prefix_min <= o.style_prefix_max && o.style_prefix_max <= 1)) {
    return absl::InvalidArgumentError("need 0 < style_prefix_min <= style_prefix_max <= 1");
  }
  if (o.mask_random_share < 0 || o.mask_random_share > 1) {
    return absl::InvalidArgumentError("mask_random_share must be in [0, 1]");
  }
  if (o.mask_continuation_share < 0 || o.mask_continuation_share > 1) {
    return absl::InvalidArgumentError("mask_continuation_share must be in [0, 1]");
  }
  if (o.keep_checkpoints < 1) return absl::InvalidArgumentError("keep_checkpoints must be >= 1");
  if (!(o.text_dropout >= 0 && o.text_dropout <= 1)) return absl::InvalidArgumentError("text_dropout must be in [0, 1]");
  if (o.acceleration_weight < 0) return absl::InvalidArgumentError("acceleration_weight must be >= 0");
  if (!o.stage1_from.empty() && o.stop_after_step > 0 && o.stop_after_step <= o.stage1_steps) {
    return absl::InvalidArgumentError(absl::StrCat("stop_after_step ", o.stop_after_step,
                                                   " lies in stage 1, which --stage1_from skips (stage 2 starts at ",
                                                   o.stage1_steps + 1, ")"));
  }
  return absl::OkStatus();
}

std::string CheckpointName(int64_t global_step) {
  return absl::StrFormat("checkpoint_%08d.safetensors", global_step);
}

// Checkpoints in `dir`, oldest first.
std::vector<std::pair<int64_t, std::string>> ListCheckpoints(const std::string& dir) {
  std::vector<std::pair<int64_t, std::string>> found;
  std::error_code error;
  if (!fs::is_directory(dir, error)) return found;
  static const std::regex kPattern("checkpoint_([0-9]+)\\.safetensors");
  for (const auto& entry : fs::directory_iterator(dir, error)) {
    std::smatch match;
    const std::string name = entry.path().filename().string();
    if (std::regex_match(name, match, kPattern)) found.emplace_back(std::stoll(match[1]), entry.path().string());
  }
  std::sort(found.begin(), found.end());
  return found;
}

class Trainer {
 public:
  explicit Trainer(TrainOptions options) : options_(std::move(options)) {}

  absl::StatusOr<TrainResult> Run() {
    start_ = Clock::now();
    PERSONA_RETURN_IF_ERROR(ValidateOptions(options_));
    PERSONA_RETURN_IF_ERROR(Prepare());
    std::optional<CheckpointReader> checkpoint;
    if (options_.resume || !options_.resume_from.empty()) {
      PERSONA_ASSIGN_OR_RETURN(checkpoint, OpenResumeCheckpoint());
      PERSONA_RETURN_IF_ERROR(RestoreFrom(*checkpoint));
    } else if (!options_.stage1_from.empty()) {
      PERSONA_RETURN_IF_ERROR(ImportStage1());
    }
    PERSONA_RETURN_IF_ERROR(WriteRunConfig());
    const std::string log_path = (fs::path(options_.out_dir) / kLogFile).string();
    PERSONA_ASSIGN_OR_RETURN(log_, CsvLog::Open(log_path, TrainLogColumns(),
                                                result_.resumed_from_step > 0 ? result_.resumed_from_step : -1));
    // The model card sums up the whole run, so a resumed run reads back the
    // steps its log kept from the invocations before it.
    if (result_.resumed_from_step > 0) {
      PERSONA_ASSIGN_OR_RETURN(earlier_steps_, ReadStepLogs(log_path));
    }
    PERSONA_ASSIGN_OR_RETURN(bool stopped, RunStage1(checkpoint ? &*checkpoint : nullptr));
    if (!stopped) {
      PERSONA_ASSIGN_OR_RETURN(stopped, RunStage2(checkpoint ? &*checkpoint : nullptr));
    }
    result_.wall_seconds = SecondsSince(start_);
    result_.total_seconds = TotalSeconds();
    if (stopped) return result_;
    PERSONA_RETURN_IF_ERROR(Export());
    result_.finished = true;
    result_.wall_seconds = SecondsSince(start_);
    result_.total_seconds = TotalSeconds();
    return result_;
  }

 private:
  double TotalSeconds() const { return elapsed_before_ + SecondsSince(start_); }

  // Everything a fresh run and a resumed run build identically.
  absl::Status Prepare() {
    PERSONA_ASSIGN_OR_RETURN(device_, model::ParseTorchDevice(options_.device));
    std::error_code error;
    fs::create_directories(fs::path(options_.out_dir) / kCheckpointDir, error);
    if (error) return absl::PermissionDeniedError(absl::StrCat(options_.out_dir, ": ", error.message()));

    PERSONA_ASSIGN_OR_RETURN(data::Beat2Dataset dataset, OpenDataset(options_.data, /*held_out=*/false));
    dataset_summary_ = dataset.report().Summary();
    PERSONA_ASSIGN_OR_RETURN(config_, model::PresetConfig(options_.preset));
    if (!options_.model_name.empty()) config_.name = options_.model_name;
    config_.speakers = SpeakersOf(dataset);
    config_.default_speaker_id = config_.speakers.front().id;
    if (!options_.whisper_weights.empty()) config_.speech.kind = "whisper_base";
    if (!options_.cmt_speech.empty()) config_.cmt_speech = options_.cmt_speech;
    if (!options_.face_path.empty()) config_.face_path = options_.face_path;
    PERSONA_RETURN_IF_ERROR(model::ApplyDecodingOverrides(options_.decoding_overrides, &config_.generation));
    PERSONA_RETURN_IF_ERROR(model::ValidateConfig(config_));

    if (!options_.stats_dir.empty()) {
      PERSONA_ASSIGN_OR_RETURN(motion::Normalizer normalizer, motion::Normalizer::LoadBeat2StatsDir(options_.stats_dir));
      normalizer_.emplace(std::move(normalizer));
      normalizer_source_ = absl::StrCat("BEAT2 statistics from ", options_.stats_dir);
    } else {
      PERSONA_ASSIGN_OR_RETURN(motion::Normalizer normalizer, NormalizerFromData(dataset));
      normalizer_.emplace(std::move(normalizer));
      normalizer_source_ = "computed from the training frames";
    }
    PERSONA_ASSIGN_OR_RETURN(TrainingSet set, TrainingSet::Create(dataset, *normalizer_, config_, options_.window_stride));
    set_.emplace(std::move(set));
    for (const data::Beat2Clip& clip : dataset.clips()) {
      train_frames_ += clip.num_frames;
      const int speaker = config_.SpeakerIndex(absl::StrCat(clip.speaker_id));
      if (speaker_betas_.count(speaker) == 0) speaker_betas_[speaker] = clip.motion.betas;
    }

    torch::manual_seed(options_.seed);
    generator_ = at::make_generator<at::CPUGeneratorImpl>(options_.seed ^ kTrainerSeedSalt);
    net_ = PersonaNet(config_);
    {
      torch::NoGradGuard no_grad;
      net_->normalizer_mean.copy_(torch::tensor(std::vector<float>(normalizer_->mean().begin(), normalizer_->mean().end())));
      net_->normalizer_std.copy_(torch::tensor(std::vector<float>(normalizer_->std().begin(), normalizer_->std().end())));
      for (const auto& [speaker, betas] : speaker_betas_) {
        const int64_t count = std::min<int64_t>(static_cast<int64_t>(betas.size()), net_->speaker_betas.size(1));
        net_->speaker_betas[speaker].narrow(0, 0, count).copy_(torch::tensor(betas).narrow(0, 0, count));
      }
      FillRestPoses();
    }
    if (!options_.whisper_weights.empty()) {
      PERSONA_ASSIGN_OR_RETURN(model::SafetensorsFile whisper, model::ReadSafetensorsFile(options_.whisper_weights));
      PERSONA_RETURN_IF_ERROR(model::ImportWhisperWeights(net_, whisper, options_.whisper_weights));
    }
    net_->to(device_);
    parameter_names_ = ParameterNames(*net_);
    sampler1_.emplace(static_cast<int64_t>(set_->windows().size()));
    sampler2_.emplace(static_cast<int64_t>(set_->windows().size()));
    DecideLosses();
    return absl::OkStatus();
  }

  void DecideLosses() {
    const LabelCoverage& c = set_->coverage();
    auto add = [this](std::string name, bool on, std::string reason) {
      result_.losses.push_back({std::move(name), on, std::move(reason)});
    };
    add("geodesic + L1 reconstruction", options_.rec_weight > 0, absl::StrCat("weight ", options_.rec_weight));
    add("L1 velocity", options_.velocity_weight > 0, absl::StrCat("weight ", options_.velocity_weight));
    add("L1 acceleration (not in the paper)", options_.acceleration_weight > 0,
        options_.acceleration_weight > 0 ? absl::StrCat("weight ", options_.acceleration_weight) : "off");
    add("commitment (every RVQ layer)", options_.commit_weight > 0, absl::StrCat("weight ", options_.commit_weight));
    semantic_on_ = c.semantic_loss() && options_.semantic_weight > 0;
    add("semantic multi-label BCE (psi)", semantic_on_,
        c.clips_with_sem == c.num_clips
            ? absl::StrCat(c.clips_with_sem, " of ", c.num_clips, " clips have sem labels")
            : absl::StrCat(c.clips_with_sem, " of ", c.num_clips, " clips have sem labels; the others teach psi ",
                           kActivityClasses, " motion-activity classes (a proxy: quintiles of the upper body's speed)"));
    contrastive_on_ = c.contrastive_loss() && options_.contrastive_weight > 0;
    add("InfoNCE on style latents", contrastive_on_,
        c.contrastive_loss()
            ? absl::StrCat(c.num_speakers, " speakers; skipped in batches without a positive and a negative pair")
            : "off: one speaker, so no negative pairs");
    phoneme_on_ = c.phoneme_loss() && options_.phoneme_weight > 0;
    add("phoneme CE on content latents", phoneme_on_,
        c.phoneme_loss() ? absl::StrCat(c.clips_with_phones, " of ", c.num_clips, " clips have phone labels")
                         : absl::StrCat("off: no TextGrid phones (0 of ", c.num_clips, " clips)"));
    add("CMT masked-token CE (4 parts)", true, "semantic-aware masking, CFG dropout 0.2");
    add("SRT residual-token CE (3 parts)", true, "target layer uniform, CFG dropout 0.1");
    const bool speech_face = EffectiveFacePath(options_) == model::kFacePathSpeech;
    add("speech-driven face L1 + velocity (not in the paper)", speech_face,
        speech_face ? absl::StrCat("jaw weight ", options_.face_jaw_weight) : "off: the face comes from its tokens");
    words_on_ = c.clips_with_text > 0;
  }

  // ---------------------------------------------------------------- resume

  // --stage1_from: the file's RVQ-VAE instead of training one. A training
  // checkpoint names its tensors "model.<path>", an exported model "<path>".
  absl::Status ImportStage1() {
    const std::string& path = options_.stage1_from;
    PERSONA_ASSIGN_OR_RETURN(ModelFile file, ReadModelFile(path));
    if (!file.train_state_json.empty()) {
      // A training checkpoint: its RVQ-VAE must have finished stage 1.
      const json train_state = json::parse(file.train_state_json, nullptr, /*allow_exceptions=*/false);
      const json options = train_state.is_object() ? train_state.value("options", json::object()) : json::object();
      const int64_t step = train_state.is_object() ? train_state.value("global_step", int64_t{0}) : int64_t{0};
      const int64_t its_stage1 = options.is_object() ? options.value("stage1_steps", int64_t{0}) : int64_t{0};
      if (step < its_stage1) {
        return absl::FailedPreconditionError(absl::StrCat("--stage1_from: ", path, " is a checkpoint at step ", step,
                                                          ", inside its stage 1 of ", its_stage1, " steps"));
      }
    }
    // Tokens of motion normalised otherwise would mean other motion.
    for (const auto& [name, ours] : {std::pair{"normalizer_mean", net_->normalizer_mean},
                                     std::pair{"normalizer_std", net_->normalizer_std}}) {
      auto record = file.tensors.tensors.find(name);
      if (record == file.tensors.tensors.end()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": no ", name, " (not a PersonaGest model)"));
      }
      PERSONA_ASSIGN_OR_RETURN(torch::Tensor theirs, TensorFromRecord(record->second, torch::kFloat32, name, path));
      if (theirs.sizes() != ours.sizes() || !torch::allclose(theirs, ours.to(torch::kCPU), 1e-5, 1e-6)) {
        return absl::FailedPreconditionError(absl::StrCat(
            "--stage1_from: ", path, " was trained with other normalisation statistics than this run's (",
            normalizer_source_, ")"));
      }
    }
    if (absl::Status imported =
            model::ImportModuleState(net_, file.tensors, "rvq.", /*require_training_state=*/false, path);
        !imported.ok()) {
      return absl::Status(imported.code(), absl::StrCat("--stage1_from: not the RVQ-VAE of a ", config_.preset,
                                                        " model with speech encoder '", config_.speech.kind,
                                                        "': ", imported.message()));
    }
    global_step_ = options_.stage1_steps;
    return absl::OkStatus();
  }

  absl::StatusOr<CheckpointReader> OpenResumeCheckpoint() {
    std::string path = options_.resume_from;
    if (path.empty()) {
      auto found = ListCheckpoints((fs::path(options_.out_dir) / kCheckpointDir).string());
      if (found.empty()) {
        return absl::NotFoundError(absl::StrCat("--resume: no checkpoint in ", options_.out_dir, "/", kCheckpointDir));
      }
      path = found.back().second;
    }
    return CheckpointReader::Open(path);
  }

  absl::Status RestoreFrom(const CheckpointReader& reader) {
    json state;
    try {
      state = json::parse(reader.state_json());
    } catch (const json::exception& e) {
      return absl::InvalidArgumentError(absl::StrCat("checkpoint state is not JSON: ", e.what()));
    }
    if (state.value("version", 0) != kCheckpointFormatVersion) {
      return absl::InvalidArgumentError("checkpoint from an incompatible persona-train version");
    }
    const json saved = state.at("options");
    const json current = OptionsFingerprint(options_);
    std::vector<std::string> differing;
    for (auto it = current.begin(); it != current.end(); ++it) {
      json saved_value;
      if (saved.contains(it.key())) {
        saved_value = saved.at(it.key());
      } else if (auto older = OlderCheckpointDefaults().find(it.key()); older != OlderCheckpointDefaults().end()) {
        saved_value = older->second;
      }
      if (saved_value != it.value()) differing.push_back(it.key());
    }
    if (!differing.empty()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "cannot resume: these options differ from the checkpoint's: ", absl::StrJoin(differing, ", ")));
    }
    if (state.at("num_windows").get<int64_t>() != static_cast<int64_t>(set_->windows().size())) {
      return absl::FailedPreconditionError("cannot resume: the training data differs from the checkpoint's");
    }
    PERSONA_RETURN_IF_ERROR(reader.RestoreModel(net_));
    at::Generator cpu = at::detail::getDefaultCPUGenerator();
    PERSONA_RETURN_IF_ERROR(reader.RestoreGenerator("torch_cpu", cpu));
    PERSONA_RETURN_IF_ERROR(reader.RestoreGenerator("trainer", generator_));
    if (device_.is_cuda()) {
      at::Generator cuda = at::globalContext().defaultGenerator(device_);
      PERSONA_RETURN_IF_ERROR(reader.RestoreGenerator("torch_cuda", cuda));
    }
    PERSONA_ASSIGN_OR_RETURN(std::vector<int64_t> order1, reader.Indices("stage1_order"));
    PERSONA_ASSIGN_OR_RETURN(std::vector<int64_t> order2, reader.Indices("stage2_order"));
    sampler1_->Restore(state.at("sampler1"), std::move(order1));
    sampler2_->Restore(state.at("sampler2"), std::move(order2));
    global_step_ = state.at("global_step").get<int64_t>();
    elapsed_before_ = state.at("elapsed_seconds").get<double>();
    result_.resumed_from_step = global_step_;
    if (state.value("device", std::string()) != options_.device) {
      PERSONA_LOG(Warning) << "resuming on another device than the checkpoint's: losses may differ in the last digits"
                           << LogField("device", options_.device)
                           << LogField("checkpoint_device", state.value("device", std::string("?")));
    }
    return absl::OkStatus();
  }

  absl::Status SaveCheckpoint() {
    CheckpointWriter writer;
    writer.AddModel(net_);
    if (stage1_optimizer_) writer.AddOptimizer("stage1", *stage1_optimizer_, parameter_names_);
    if (cmt_optimizer_) writer.AddOptimizer("cmt", *cmt_optimizer_, parameter_names_);
    if (srt_optimizer_) writer.AddOptimizer("srt", *srt_optimizer_, parameter_names_);
    at::Generator cpu = at::detail::getDefaultCPUGenerator();
    writer.AddGenerator("torch_cpu", cpu);
    writer.AddGenerator("trainer", generator_);
    if (device_.is_cuda()) {
      at::Generator cuda = at::globalContext().defaultGenerator(device_);
      writer.AddGenerator("torch_cuda", cuda);
    }
    writer.AddIndices("stage1_order", sampler1_->order());
    writer.AddIndices("stage2_order", sampler2_->order());
    json state = {{"version", kCheckpointFormatVersion},
                  {"global_step", global_step_},
                  {"elapsed_seconds", TotalSeconds()},
                  {"num_windows", set_->windows().size()},
                  {"device", options_.device},
                  {"sampler1", sampler1_->State()},
                  {"sampler2", sampler2_->State()},
                  {"options", OptionsFingerprint(options_)}};
    writer.SetState(state.dump());
    const fs::path dir = fs::path(options_.out_dir) / kCheckpointDir;
    PERSONA_RETURN_IF_ERROR(writer.Write((dir / CheckpointName(global_step_)).string()));
    auto found = ListCheckpoints(dir.string());
    for (size_t i = 0; i + options_.keep_checkpoints < found.size(); ++i) {
      std::error_code error;
      fs::remove(found[i].second, error);
    }
    return absl::OkStatus();
  }

  // After each global step: checkpoint when due; true = stop here.
  absl::StatusOr<bool> AfterStep() {
    const bool stop = options_.stop_after_step > 0 && global_step_ == options_.stop_after_step;
    const bool due = options_.checkpoint_every > 0 && global_step_ % options_.checkpoint_every == 0;
    if (stop || due) PERSONA_RETURN_IF_ERROR(SaveCheckpoint());
    return stop;
  }

  absl::Status RecordStep(StepLog log) {
    log.global_step = global_step_;
    log.elapsed_seconds = TotalSeconds();
    std::map<std::string, std::string> row = {{"stage", absl::StrCat(log.stage)},
                                              {"step", absl::StrCat(log.step)},
                                              {"global_step", absl::StrCat(log.global_step)},
                                              {"elapsed_s", absl::StrFormat("%.3f", log.elapsed_seconds)}};
    for (const auto& [column, value] : log.values) row[column] = Cell(value);
    PERSONA_RETURN_IF_ERROR(log_->Append(row));
    result_.steps.push_back(std::move(log));
    return absl::OkStatus();
  }

  // ---------------------------------------------------------------- stage 1

  // Columns [first, first + count) of a per-frame array of the training
  // clips (rows of `row_dims` values) over `windows`: (B, W, count), on the
  // device.
  torch::Tensor WindowRows(const std::vector<int64_t>& windows, std::vector<float> TrainingClip::*array,
                           int64_t row_dims, int64_t first, int64_t count) const {
    const int64_t frames = set_->window_frames();
    auto rows = torch::empty({static_cast<int64_t>(windows.size()), frames, count});
    for (size_t b = 0; b < windows.size(); ++b) {
      const WindowRef& ref = set_->windows()[windows[b]];
      const float* source = (set_->clips()[ref.clip].*array).data() + static_cast<size_t>(ref.start) * row_dims;
      float* out = rows[static_cast<int64_t>(b)].data_ptr<float>();
      for (int64_t t = 0; t < frames; ++t) std::copy_n(source + t * row_dims + first, count, out + t * count);
    }
    return rows.to(device_);
  }

  // The frame audio features (B, W, F) of `windows`, on the device.
  torch::Tensor WindowAudio(const std::vector<int64_t>& windows) const {
    return WindowRows(windows, &TrainingClip::audio_features, audio::kFrameFeatureDims, 0, audio::kFrameFeatureDims);
  }

  Stage1Batch MakeStage1Batch(const std::vector<int64_t>& windows) {
    const int64_t batch = static_cast<int64_t>(windows.size());
    const int64_t frames = set_->window_frames(), tokens = set_->tokens_per_window();
    const int classes = config_.rvq.num_semantic_classes;
    auto features = torch::empty({batch, frames, motion::kFrameFeatureDims});
    auto words = torch::zeros({batch, frames}, torch::kLong);
    auto intensity = torch::zeros({batch, tokens});
    auto sem_targets = torch::zeros({batch, tokens, classes});
    auto sem_valid = torch::zeros({batch, tokens}, torch::kBool);
    auto phones = torch::full({batch, tokens}, -1, torch::kLong);
    auto speakers = torch::empty({batch}, torch::kLong);
    const bool whisper = config_.speech.kind == "whisper_base";
    std::vector<torch::Tensor> mels;
    for (int64_t b = 0; b < batch; ++b) {
      const WindowRef& ref = set_->windows()[windows[b]];
      const TrainingClip& clip = set_->clips()[ref.clip];
      std::copy_n(clip.features.data() + static_cast<size_t>(ref.start) * motion::kFrameFeatureDims,
                  frames * motion::kFrameFeatureDims, features[b].data_ptr<float>());
      auto* word_row = words[b].data_ptr<int64_t>();
      for (int64_t t = 0; t < frames; ++t) word_row[t] = clip.word_ids[ref.start + t];
      TokenLabels labels = set_->Labels(static_cast<int>(windows[b]), classes);
      std::copy(labels.intensity.begin(), labels.intensity.end(), intensity[b].data_ptr<float>());
      std::copy(labels.semantic_targets.begin(), labels.semantic_targets.end(), sem_targets[b].data_ptr<float>());
      for (int64_t k = 0; k < tokens; ++k) {
        sem_valid[b][k] = static_cast<bool>(labels.semantic_valid[k]);
        phones[b][k] = labels.phones[k];
      }
      speakers[b] = clip.speaker_index;
      if (whisper) {
        std::vector<float> mel = set_->WindowMel(static_cast<int>(windows[b]));
        const int64_t rows = static_cast<int64_t>(mel.size()) / audio::kNumMels;
        mels.push_back(torch::tensor(mel).view({rows, audio::kNumMels}));
      }
    }
    Stage1Batch out;
    out.part_known = PartKnown(windows);
    out.features = features.to(device_);
    out.audio = WindowAudio(windows);
    if (whisper) out.mel = torch::stack(mels).to(device_);
    if (words_on_) out.words = words.to(device_);
    if (semantic_on_) out.intensity = intensity.to(device_);
    out.sem_targets = sem_targets.to(device_);
    out.sem_valid = sem_valid.to(device_);
    out.phones = phones.to(device_);
    out.speakers = speakers.to(device_);
    return out;
  }

  // (B, kNumBodyParts) float on the device: 1 where window b's clip
  // captured the part (TrainingClip::part_known).
  torch::Tensor PartKnown(const std::vector<int64_t>& windows) const {
    auto known = torch::ones({static_cast<int64_t>(windows.size()), motion::kNumBodyParts});
    for (size_t b = 0; b < windows.size(); ++b) {
      const TrainingClip& clip = set_->clips()[set_->windows()[windows[b]].clip];
      for (int part = 0; part < motion::kNumBodyParts; ++part) {
        if (!clip.part_known[part]) known[static_cast<int64_t>(b)][part] = 0.0f;
      }
    }
    return known.to(device_);
  }

  std::vector<torch::Tensor> Stage1Parameters() {
    std::vector<torch::Tensor> parameters;
    for (const auto& item : net_->rvq()->named_parameters(/*recurse=*/true)) {
      // The Whisper encoder is frozen (paper Appendix B.1); its projection trains.
      if (item.key().rfind("speech_whisper.encoder.", 0) == 0) {
        item.value().set_requires_grad(false);
        continue;
      }
      parameters.push_back(item.value());
    }
    return parameters;
  }

  static void ClearGradients(std::vector<torch::Tensor>& parameters) {
    // Undefined (not zero) gradients, so a parameter that got no gradient is
    // skipped by Adam in a fresh run and in a resumed one alike.
    for (torch::Tensor& p : parameters) p.mutable_grad() = torch::Tensor();
  }

  torch::optim::AdamOptions AdamFor(double lr, double weight_decay) const {
    return torch::optim::AdamOptions(lr)
        .betas(std::make_tuple(options_.beta1, options_.beta2))
        .weight_decay(weight_decay);
  }

  // An Adam over `parameters` with weight decay on those Decays() allows
  // (names relative to the module `prefix` names, e.g. "rvq.").
  std::unique_ptr<torch::optim::Adam> MakeAdam(const std::vector<torch::Tensor>& parameters, double lr,
                                               const std::string& prefix) const {
    std::vector<torch::Tensor> decayed, undecayed;
    for (const torch::Tensor& p : parameters) {
      const std::string& name = parameter_names_.at(p.unsafeGetTensorImpl());
      const std::string local = name.rfind(prefix, 0) == 0 ? name.substr(prefix.size()) : name;
      (WeightDecayApplies(local, p.dim()) ? decayed : undecayed).push_back(p);
    }
    std::vector<torch::optim::OptimizerParamGroup> groups;
    if (!decayed.empty()) {
      groups.emplace_back(decayed, std::make_unique<torch::optim::AdamOptions>(AdamFor(lr, options_.weight_decay)));
    }
    if (!undecayed.empty()) {
      groups.emplace_back(undecayed, std::make_unique<torch::optim::AdamOptions>(AdamFor(lr, 0.0)));
    }
    return std::make_unique<torch::optim::Adam>(std::move(groups), AdamFor(lr, options_.weight_decay));
  }

  static void SetLearningRate(torch::optim::Adam& optimizer, double lr) {
    for (auto& group : optimizer.param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
  }

  absl::StatusOr<bool> RunStage1(const CheckpointReader* checkpoint) {
    const int64_t total = options_.stage1_steps;
    if (global_step_ >= total) return false;
    net_->train();
    stage1_parameters_ = Stage1Parameters();
    stage1_optimizer_ = MakeAdam(stage1_parameters_, options_.stage1_lr, "rvq.");
    if (checkpoint != nullptr && global_step_ > 0) {
      PERSONA_RETURN_IF_ERROR(checkpoint->RestoreOptimizer("stage1", *stage1_optimizer_, parameter_names_));
    }
    return RunSteps("stage 1 RVQ-VAE", /*first_global_step=*/0, total,
                    [this](int64_t step) { return Stage1Step(step); });
  }

  // Runs a stage's steps from where global_step_ stands to `total` (steps
  // of the stage, which began after `first_global_step`), logging and
  // checkpointing each. True when AfterStep asked to stop early.
  template <typename StepFn>
  absl::StatusOr<bool> RunSteps(const char* label, int64_t first_global_step, int64_t total, StepFn step_fn) {
    ProgressBar bar(label, total, global_step_ - first_global_step, options_.progress);
    for (int64_t step = global_step_ - first_global_step + 1; step <= total; ++step) {
      StepLog log = step_fn(step);
      ++global_step_;
      bar.Update(step, log.values["loss"]);
      PERSONA_RETURN_IF_ERROR(RecordStep(std::move(log)));
      PERSONA_ASSIGN_OR_RETURN(bool stop, AfterStep());
      if (stop) return true;
    }
    bar.Finish();
    return false;
  }

  StepLog Stage1Step(int64_t step) {
    auto& rvq = net_->rvq();
    Stage1Batch batch = MakeStage1Batch(sampler1_->Next(options_.batch, generator_));
    if (batch.words.defined() && options_.text_dropout > 0) {
      // Whole windows without their transcript, as a client that sends none.
      auto keep = torch::rand({batch.words.size(0), 1}, generator_).ge(options_.text_dropout).to(device_);
      batch.words = batch.words * keep.to(batch.words.dtype());
    }
    model::nn::RvqForward out =
        rvq->forward(net_->SplitParts(batch.features), batch.audio, batch.mel, batch.words, batch.intensity);
    ReconstructionLosses rec = ComputeReconstructionLosses(net_->JoinParts(out.reconstruction), batch.features,
                                                           net_->normalizer_mean, net_->normalizer_std,
                                                           batch.part_known);
    StepLog log;
    log.stage = 1;
    log.step = step;
    torch::Tensor total = options_.rec_weight * (rec.geodesic + rec.l1_other) +
                          options_.velocity_weight * rec.velocity + options_.commit_weight * out.commit_loss;
    if (options_.acceleration_weight > 0) {
      total = total + options_.acceleration_weight * rec.acceleration;
      log.values["acceleration"] = rec.acceleration.item<double>();
    }
    log.values["rec_geodesic"] = rec.geodesic.item<double>();
    log.values["rec_l1"] = rec.l1_other.item<double>();
    log.values["velocity"] = rec.velocity.item<double>();
    log.values["commit"] = out.commit_loss.item<double>();
    if (semantic_on_) {
      torch::Tensor loss = SemanticLoss(out.semantic_logits, batch.sem_targets, batch.sem_valid);
      if (loss.defined()) {
        total = total + options_.semantic_weight * loss;
        log.values["semantic"] = loss.item<double>();
      }
    }
    if (contrastive_on_) {
      std::vector<torch::Tensor> captured;
      for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
        captured.push_back(batch.part_known.select(1, part).gt(0.5));
      }
      // On the continuous style residual, not the quantised z_s (rvq_vae.h).
      torch::Tensor loss = StyleContrastiveLoss(
          {out.style_residual.begin(), out.style_residual.begin() + model::nn::kNumStyledParts}, batch.speakers,
          options_.contrastive_temperature, captured);
      if (loss.defined()) {
        total = total + options_.contrastive_weight * loss;
        log.values["contrastive"] = loss.item<double>();
      }
    }
    if (phoneme_on_) {
      torch::Tensor sum;
      for (int part = 0; part < model::nn::kNumParts; ++part) {
        // A part's content only learns phonemes where its source captured it.
        auto phones = batch.phones.masked_fill(batch.part_known.select(1, part).le(0.5).unsqueeze(1), -1);
        torch::Tensor loss = PhonemeLoss(rvq->PhonemeLogits(out.content[part]), phones);
        if (loss.defined()) sum = sum.defined() ? sum + loss : loss;
      }
      if (sum.defined()) {
        auto loss = sum / static_cast<double>(model::nn::kNumParts);
        total = total + options_.phoneme_weight * loss;
        log.values["phoneme"] = loss.item<double>();
      }
    }
    ClearGradients(stage1_parameters_);
    total.backward();
    torch::nn::utils::clip_grad_norm_(stage1_parameters_, options_.grad_clip);
    stage1_optimizer_->step();
    double perplexity = 0;
    for (double p : out.perplexity) perplexity += p;
    log.values["perplexity"] = perplexity / static_cast<double>(out.perplexity.size());
    log.values["lr"] = options_.stage1_lr;
    log.values["loss"] = total.item<double>();
    return log;
  }

  // ---------------------------------------------------------------- stage 2

  void BuildTokenCache() {
    torch::NoGradGuard no_grad;
    auto& rvq = net_->rvq();
    rvq->eval();
    for (auto& p : rvq->parameters()) p.set_requires_grad(false);
    const int64_t count = static_cast<int64_t>(set_->windows().size());
    std::vector<std::vector<torch::Tensor>> tokens(model::nn::kNumParts);
    std::vector<torch::Tensor> speech, scores, speakers;
    for (int64_t first = 0; first < count; first += kCacheChunk) {
      std::vector<int64_t> windows;
      for (int64_t w = first; w < std::min(count, first + kCacheChunk); ++w) windows.push_back(w);
      Stage1Batch batch = MakeStage1Batch(windows);
      auto e_a = rvq->EncodeSpeech(batch.audio, batch.mel);
      auto text = rvq->EncodeText(batch.words, e_a.size(0), e_a.size(1));
      auto logits = rvq->SemanticLogits(e_a, text);
      auto indices = rvq->Tokenize(net_->SplitParts(batch.features), logits);
      for (int part = 0; part < model::nn::kNumParts; ++part) tokens[part].push_back(indices[part]);
      if (!net_->cmt_speech_encoder()) speech.push_back(e_a);
      scores.push_back(model::SemanticScore(logits));
      speakers.push_back(batch.speakers);
    }
    for (int part = 0; part < model::nn::kNumParts; ++part) {
      cache_.tokens.push_back(torch::cat(tokens[part]));
      cache_.cpu_tokens.push_back(cache_.tokens.back().to(torch::kCPU));
    }
    if (!speech.empty()) cache_.speech = torch::cat(speech);
    cache_.semantic_score = torch::cat(scores);
    cache_.speakers = torch::cat(speakers);
  }

  absl::StatusOr<bool> RunStage2(const CheckpointReader* checkpoint) {
    BuildTokenCache();
    for (int part = 0; part < model::nn::kNumParts; ++part) {
      cmt_parameters_.push_back(net_->cmt(part)->parameters());
    }
    // The CMTs' own speech encoder trains with them, clipped on its own.
    if (net_->cmt_speech_encoder()) cmt_parameters_.push_back(net_->cmt_speech_encoder()->parameters());
    // So does the speech-driven face path.
    if (net_->speech_face()) cmt_parameters_.push_back(net_->speech_face()->parameters());
    for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
      srt_parameters_.push_back(net_->srt(part)->parameters());
    }
    std::vector<torch::Tensor> all_cmt, all_srt;
    for (const auto& p : cmt_parameters_) all_cmt.insert(all_cmt.end(), p.begin(), p.end());
    for (const auto& p : srt_parameters_) all_srt.insert(all_srt.end(), p.begin(), p.end());
    cmt_optimizer_ = MakeAdam(all_cmt, options_.cmt_lr, "");
    srt_optimizer_ = MakeAdam(all_srt, options_.srt_lr, "");
    stage1_optimizer_.reset();
    const int64_t first = options_.stage1_steps;
    const int64_t total = options_.stage2_steps;
    if (checkpoint != nullptr && global_step_ > first) {
      PERSONA_RETURN_IF_ERROR(checkpoint->RestoreOptimizer("cmt", *cmt_optimizer_, parameter_names_));
      PERSONA_RETURN_IF_ERROR(checkpoint->RestoreOptimizer("srt", *srt_optimizer_, parameter_names_));
    }
    for (int part = 0; part < model::nn::kNumParts; ++part) net_->cmt(part)->train();
    if (net_->cmt_speech_encoder()) net_->cmt_speech_encoder()->train();
    if (net_->speech_face()) net_->speech_face()->train();
    for (int part = 0; part < model::nn::kNumStyledParts; ++part) net_->srt(part)->train();
    return RunSteps("stage 2 CMT+SRT", first, total, [this](int64_t step) { return Stage2Step(step); });
  }

  // Learning rate at `step` (1-based) of `total` with one decay at `at`.
  double DecayedRate(double base, int64_t step, int64_t total, double at) const {
    return step - 1 >= static_cast<int64_t>(std::floor(at * static_cast<double>(total))) ? base * options_.lr_decay
                                                                                         : base;
  }

  // The normalised face features (B, W, face dims) of `windows`.
  torch::Tensor WindowFace(const std::vector<int64_t>& windows) const {
    return WindowRows(windows, &TrainingClip::features, motion::kFrameFeatureDims, motion::kFaceOffset,
                      motion::kFaceDims);
  }

  // TrainOptions::face_jaw_weight: weighted L1 of the face features and of
  // their frame differences.
  // `captured` (B) is 1 for the windows whose source has a face; the
  // others teach nothing.
  torch::Tensor FaceLoss(const torch::Tensor& predicted, const torch::Tensor& target,
                         const torch::Tensor& captured) const {
    auto weight = torch::ones({motion::kFaceDims}, predicted.options());
    weight.narrow(0, 0, motion::kRot6dDims).fill_(options_.face_jaw_weight);
    weight = weight / weight.mean();
    const int64_t frames = predicted.size(1);
    auto velocity = [frames](const torch::Tensor& x) { return x.narrow(1, 1, frames - 1) - x.narrow(1, 0, frames - 1); };
    if (captured.min().item<float>() > 0.5f) {
      return ((predicted - target).abs() * weight).mean() +
             options_.velocity_weight * ((velocity(predicted) - velocity(target)).abs() * weight).mean();
    }
    auto rows = captured.view({-1, 1, 1}).to(predicted.dtype());
    auto denominator = (captured.sum() * static_cast<double>(frames * motion::kFaceDims)).clamp_min(1.0);
    return ((predicted - target).abs() * weight * rows).sum() / denominator +
           options_.velocity_weight * ((velocity(predicted) - velocity(target)).abs() * weight * rows).sum() /
               denominator;
  }

  StepLog Stage2Step(int64_t step) {
    const std::vector<int64_t> windows = sampler2_->Next(options_.batch, generator_);
    const int64_t batch = static_cast<int64_t>(windows.size());
    const int64_t tokens = set_->tokens_per_window();
    auto index = torch::tensor(windows, torch::kLong).to(device_);
    // The CMTs' own encoder reads the windows' frame features, copied from
    // the training set per batch: a per-window cache would hold every
    // overlapping window's frames (6.4x the clips' size at stride 20).
    auto speech = net_->cmt_speech_encoder() ? net_->cmt_speech_encoder()->forward(WindowAudio(windows))
                                             : cache_.speech.index_select(0, index);
    auto score = cache_.semantic_score.index_select(0, index);
    auto speakers = cache_.speakers.index_select(0, index);
    auto part_known = PartKnown(windows);
    StepLog log;
    log.stage = 2;
    log.step = step;

    torch::Tensor cmt_total;
    double cmt_accuracy = 0;
    for (int part = 0; part < model::nn::kNumParts; ++part) {
      auto& cmt = net_->cmt(part);
      auto ids = cache_.tokens[part].index_select(0, index).select(2, 0);
      MaskedInput masked = SemanticAwareMask(ids, score, cmt->mask_id(), cmt->num_codes(),
                                             options_.mask_random_share, generator_,
                                             options_.mask_continuation_share);
      auto use_condition = torch::rand({batch}, generator_).ge(config_.cmt_cond_drop_prob).to(device_);
      auto is_target = masked.is_target.logical_and(part_known.select(1, part).gt(0.5).unsqueeze(1));
      TokenLoss loss = MaskedTokenLoss(cmt(masked.input_ids, speech, speakers, use_condition), ids, is_target);
      cmt_total = cmt_total.defined() ? cmt_total + loss.loss : loss.loss;
      cmt_accuracy += loss.accuracy;
    }

    const int64_t layers_count = config_.rvq.num_style_layers();
    const int64_t prefix_min = std::max<int64_t>(1, std::llround(std::ceil(options_.style_prefix_min * tokens)));
    const int64_t prefix_max = std::max<int64_t>(prefix_min, static_cast<int64_t>(options_.style_prefix_max * tokens));
    torch::Tensor srt_total;
    double srt_accuracy = 0;
    for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
      auto& srt = net_->srt(part);
      auto part_tokens = cache_.tokens[part].index_select(0, index);
      auto content = part_tokens.select(2, 0);
      auto style = part_tokens.narrow(2, 1, layers_count);
      auto layers = torch::randint(0, layers_count, {batch}, generator_, torch::kLong).to(device_);
      auto content_embedding = srt->InputEmbedding(content, style, 0);
      std::vector<torch::Tensor> layer_embeddings;
      for (int64_t l = 0; l + 1 < layers_count; ++l) {
        layer_embeddings.push_back(srt->AddLayer(torch::zeros_like(content_embedding), style.select(2, l), l));
      }
      auto input = CumulativeStyleInput(content_embedding, layer_embeddings, layers);
      // The reference: a random 25-50 % span of a random window of the same speaker.
      auto draws = torch::rand({batch, 3}, generator_);
      auto reference = torch::full({batch, prefix_max, layers_count}, -1, torch::kLong);
      auto padding = torch::ones({batch, prefix_max}, torch::kBool);
      for (int64_t b = 0; b < batch; ++b) {
        const int speaker = set_->clips()[set_->windows()[windows[b]].clip].speaker_index;
        const std::vector<int>& capturing = set_->WindowsOfSpeaker(speaker, static_cast<motion::BodyPart>(part));
        // No window of the speaker captured the part: the sample's own (its
        // loss is masked below; a reference keeps the attention finite).
        const std::vector<int> own = {static_cast<int>(windows[b])};
        const std::vector<int>& same = capturing.empty() ? own : capturing;
        const int64_t pick = std::min<int64_t>(static_cast<int64_t>(draws[b][0].item<float>() * same.size()),
                                               static_cast<int64_t>(same.size()) - 1);
        const int64_t length = std::min(prefix_max, prefix_min + static_cast<int64_t>(draws[b][1].item<float>() *
                                                                                       (prefix_max - prefix_min + 1)));
        const int64_t start = std::min(tokens - length,
                                       static_cast<int64_t>(draws[b][2].item<float>() * (tokens - length + 1)));
        reference[b].narrow(0, 0, length).copy_(
            cache_.cpu_tokens[part][same[pick]].narrow(0, start, length).narrow(1, 1, layers_count));
        padding[b].narrow(0, 0, length).fill_(false);
      }
      auto global = srt->GlobalStyle(reference.to(device_), padding.to(device_));
      auto use_condition = torch::rand({batch}, generator_).ge(config_.srt_cond_drop_prob).to(device_);
      auto logits = srt(input, layers, global, use_condition);
      auto targets = style.gather(2, layers.view({-1, 1, 1}).expand({batch, tokens, 1})).squeeze(2);
      auto is_target = part_known.select(1, part).gt(0.5).unsqueeze(1).expand_as(targets);
      TokenLoss loss = MaskedTokenLoss(logits, targets, is_target);
      srt_total = srt_total.defined() ? srt_total + loss.loss : loss.loss;
      srt_accuracy += loss.accuracy;
    }

    torch::Tensor face_total;
    if (net_->speech_face()) {
      face_total = FaceLoss(net_->speech_face()->forward(WindowAudio(windows), speakers), WindowFace(windows),
                            part_known.select(1, static_cast<int>(motion::BodyPart::kFace)));
      log.values["face_loss"] = face_total.item<double>();
    }

    std::vector<torch::Tensor> all;
    for (const auto& p : cmt_parameters_) all.insert(all.end(), p.begin(), p.end());
    for (const auto& p : srt_parameters_) all.insert(all.end(), p.begin(), p.end());
    ClearGradients(all);
    (face_total.defined() ? cmt_total + srt_total + face_total : cmt_total + srt_total).backward();
    // Each transformer is its own network (paper: one per part): clip each.
    for (auto& p : cmt_parameters_) torch::nn::utils::clip_grad_norm_(p, options_.grad_clip);
    for (auto& p : srt_parameters_) torch::nn::utils::clip_grad_norm_(p, options_.grad_clip);
    const double cmt_lr = DecayedRate(options_.cmt_lr, step, options_.stage2_steps, options_.cmt_decay_at);
    const double srt_lr = DecayedRate(options_.srt_lr, step, options_.stage2_steps, options_.srt_decay_at);
    SetLearningRate(*cmt_optimizer_, cmt_lr);
    SetLearningRate(*srt_optimizer_, srt_lr);
    cmt_optimizer_->step();
    srt_optimizer_->step();

    const double cmt_mean = cmt_total.item<double>() / model::nn::kNumParts;
    const double srt_mean = srt_total.item<double>() / model::nn::kNumStyledParts;
    log.values["cmt_loss"] = cmt_mean;
    log.values["cmt_acc"] = cmt_accuracy / model::nn::kNumParts;
    log.values["srt_loss"] = srt_mean;
    log.values["srt_acc"] = srt_accuracy / model::nn::kNumStyledParts;
    log.values["lr"] = cmt_lr;
    log.values["srt_lr"] = srt_lr;
    log.values["loss"] = cmt_mean + srt_mean;
    return log;
  }

  // ---------------------------------------------------------------- export

  // Each speaker's rest pose: the mean (denormalised) features of its
  // calmest fifth of frames (activity class 0); the mean pose for a speaker
  // without frames.
  void FillRestPoses() {
    const int64_t dims = motion::kFrameFeatureDims;
    std::vector<std::vector<double>> sums(config_.speakers.size(), std::vector<double>(dims, 0.0));
    std::vector<int64_t> counts(config_.speakers.size(), 0);
    for (const TrainingClip& clip : set_->clips()) {
      for (int t = 0; t < clip.num_frames && t < static_cast<int>(clip.activity_class.size()); ++t) {
        if (clip.activity_class[t] != 0) continue;
        const float* row = clip.features.data() + static_cast<size_t>(t) * dims;
        for (int64_t d = 0; d < dims; ++d) sums[clip.speaker_index][d] += row[d];
        ++counts[clip.speaker_index];
      }
    }
    for (size_t s = 0; s < sums.size(); ++s) {
      auto rest = torch::zeros({dims});
      if (counts[s] > 0) {
        std::vector<float> mean(dims);
        for (int64_t d = 0; d < dims; ++d) mean[d] = static_cast<float>(sums[s][d] / counts[s]);
        rest = torch::tensor(mean);
      }
      net_->speaker_rest_pose[static_cast<int64_t>(s)].copy_(net_->Denormalize(rest.to(net_->normalizer_mean.device())));
    }
  }

  // Each speaker's default style: the global style token of every training
  // window's style prefix, averaged.
  std::vector<bool> FillDefaultStyles() {
    torch::NoGradGuard no_grad;
    net_->eval();
    const int64_t prefix = model::StyleChunkTokens(config_);
    const int64_t layers_count = config_.rvq.num_style_layers();
    std::vector<bool> filled(config_.speakers.size(), false);
    for (size_t s = 0; s < config_.speakers.size(); ++s) {
      if (set_->WindowsOfSpeaker(static_cast<int>(s)).empty()) continue;
      for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
        // A part the speaker's clips lack takes every speaker's who has it.
        std::vector<int> windows = set_->WindowsOfSpeaker(static_cast<int>(s), static_cast<motion::BodyPart>(part));
        if (windows.empty()) {
          for (size_t other = 0; other < config_.speakers.size(); ++other) {
            const std::vector<int>& more =
                set_->WindowsOfSpeaker(static_cast<int>(other), static_cast<motion::BodyPart>(part));
            windows.insert(windows.end(), more.begin(), more.end());
          }
        }
        if (windows.empty()) continue;
        auto index = torch::tensor(std::vector<int64_t>(windows.begin(), windows.end()), torch::kLong).to(device_);
        auto style = cache_.tokens[part].index_select(0, index).narrow(1, 0, prefix).narrow(2, 1, layers_count);
        net_->default_style[static_cast<int64_t>(s)][part].copy_(net_->srt(part)->GlobalStyle(style).mean(0));
      }
      filled[s] = true;
    }
    return filled;
  }

  static std::string CmtSpeechText(const model::ModelConfig& config) {
    if (config.cmt_speech == model::kCmtSpeechRvqEncoder) return "the RVQ-VAE's speech encoder, frozen";
    return absl::StrCat("their own speech encoder (", config.cmt_speech_hidden, " channels, dropout ",
                        config.cmt_speech_dropout, "), trained in stage 2");
  }

  // Seconds of training motion per speaker and part: an imported clip
  // teaches only the parts its source captured.
  std::string PartSecondsTable(const model::ModelConfig& config) const {
    const LabelCoverage& c = set_->coverage();
    std::string table = "Seconds of motion trained on, per speaker and part (a part a source lacks, such as "
                        "video fits' hands or mocap's face, is not learnt from):\n\n| speaker |";
    for (motion::BodyPart part : motion::kAllBodyParts) absl::StrAppend(&table, " ", motion::BodyPartName(part), " |");
    absl::StrAppend(&table, "\n|---|---|---|---|---|\n");
    for (size_t s = 0; s < config.speakers.size() && s < c.seconds_of_speaker_part.size(); ++s) {
      absl::StrAppend(&table, "| ", config.speakers[s].name, " (id ", config.speakers[s].id, ") |");
      for (double seconds : c.seconds_of_speaker_part[s]) absl::StrAppend(&table, absl::StrFormat(" %.1f |", seconds));
      absl::StrAppend(&table, "\n");
    }
    return table + "\n";
  }

  std::string ModelCard(const model::ModelConfig& config) const {
    const LabelCoverage& c = set_->coverage();
    std::string card = absl::StrCat("# ", config.name, "\n\n",
                                    "PersonaGest model (preset `", config.preset, "`) trained by persona-train ",
                                    Version(), ".\n\n## Training data\n\n");
    const TrainOptions& o = options_;
    if (!o.data.motion_npz.empty()) {
      absl::StrAppend(&card, "- one clip: `", fs::path(o.data.motion_npz).filename().string(), "` + `",
                      fs::path(o.data.audio).filename().string(), "`, its first ",
                      absl::StrFormat("%.0f", 100 * o.data.train_fraction), " % (", train_frames_,
                      " frames, ", absl::StrFormat("%.1f", train_frames_ / 30.0), " s); the rest is held out\n");
    } else {
      absl::StrAppend(&card, "- BEAT2 directory, split `", o.data.train_split, "`: ", c.num_clips, " clips, ",
                      train_frames_, " frames (", absl::StrFormat("%.1f", train_frames_ / 30.0 / 60.0), " min)\n");
    }
    std::vector<std::string> names;
    for (const auto& s : config.speakers) names.push_back(absl::StrCat(s.name, " (id ", s.id, ")"));
    absl::StrAppend(&card, "- speakers: ", absl::StrJoin(names, ", "), "\n",
                    "- ", set_->windows().size(), " training windows of ", set_->window_frames(),
                    " frames at stride ", o.window_stride, "\n",
                    "- labels: ", c.clips_with_text, " of ", c.num_clips, " clips with TextGrids, ",
                    c.clips_with_sem, " with sem files\n",
                    "- normalisation: ", normalizer_source_, " (stored in the checkpoint)\n\n",
                    PartSecondsTable(config),
                    "## Training\n\n",
                    "| setting | value |\n|---|---|\n",
                    o.stage1_from.empty()
                        ? absl::StrCat("| stage 1 (RVQ-VAE) steps | ", o.stage1_steps, " |\n")
                        : absl::StrCat("| stage 1 (RVQ-VAE) | from `", o.stage1_from, "` |\n"),
                    "| stage 2 (CMT + SRT) steps | ", o.stage2_steps, " |\n",
                    "| CMT speech input | ", CmtSpeechText(config), " |\n",
                    "| batch | ", o.batch, " windows |\n",
                    words_on_ ? absl::StrCat("| words (text embedding) | from the TextGrids; each stage-1 window without "
                                             "them with probability ", o.text_dropout, " |\n")
                              : std::string(),
                    "| learning rates | RVQ-VAE ", o.stage1_lr, ", CMT ", o.cmt_lr, " (x", o.lr_decay, " at ",
                    absl::StrFormat("%.0f", 100 * o.cmt_decay_at), " %), SRT ", o.srt_lr, " (x", o.lr_decay, " at ",
                    absl::StrFormat("%.0f", 100 * o.srt_decay_at), " %) |\n",
                    "| optimizer | Adam, weight decay ", o.weight_decay, ", betas (", o.beta1, ", ", o.beta2,
                    "), gradient clipping ", o.grad_clip, " |\n",
                    "| seed | ", o.seed, " |\n",
                    "| device | ", o.device, " |\n",
                    "| wall time | ", FormatDuration(TotalSeconds()), " |\n\n",
                    "Losses:\n\n| loss | on | note |\n|---|---|---|\n");
    for (const LossSwitch& loss : result_.losses) {
      absl::StrAppend(&card, "| ", loss.name, " | ", loss.on ? "yes" : "**no**", " | ", loss.reason, " |\n");
    }
    absl::StrAppend(&card, "\nFinal training losses (mean of the last 10 % of each stage's steps):\n\n",
                    FinalLossTable(), "\n");
    if (!o.command_line.empty()) absl::StrAppend(&card, "Command:\n\n    ", o.command_line, "\n\n");
    absl::StrAppend(&card,
                    "## Limits\n\n"
                    "- Trained on ", c.num_speakers, c.num_speakers == 1 ? " speaker" : " speakers", " and ",
                    absl::StrFormat("%.1f", train_frames_ / 30.0 / 60.0),
                    " minutes of motion: it reproduces that data's gesture vocabulary and will not generalise "
                    "to other speakers' styles.\n");
    if (!semantic_on_ || !phoneme_on_) {
      absl::StrAppend(&card, "- ");
      if (!semantic_on_) {
        absl::StrAppend(&card, "psi (the semantic predictor) is untrained: SMoC's routing and the semantic "
                               "remasking score follow an untrained function of the speech.");
      }
      if (!semantic_on_ && !phoneme_on_) absl::StrAppend(&card, " ");
      if (!phoneme_on_) {
        absl::StrAppend(&card, "Without TextGrids there is no phoneme supervision and the text embedding is untrained.");
      }
      absl::StrAppend(&card, "\n");
    }
    if (semantic_on_ && c.clips_with_sem < c.num_clips) {
      absl::StrAppend(&card, "- Without BEAT sem labels psi learns motion-activity classes from the speech, not "
                             "gesture semantics: SMoC's regions and the remasking score follow how much the speaker "
                             "moves, not what the gesture means.\n");
    }
    if (!contrastive_on_) {
      absl::StrAppend(&card, "- With one speaker the contrastive loss cannot run, so content and style are not "
                             "pushed apart and the disentanglement probe is not applicable.\n");
    }
    return card;
  }

  std::string FinalLossTable() const {
    std::string table = "| stage | value | mean |\n|---|---|---|\n";
    for (int stage : {1, 2}) {
      std::vector<const StepLog*> logs;
      for (const std::vector<StepLog>* steps : {&earlier_steps_, &result_.steps}) {
        for (const StepLog& log : *steps) {
          if (log.stage == stage) logs.push_back(&log);
        }
      }
      if (logs.empty()) continue;
      const size_t tail = std::max<size_t>(1, logs.size() / 10);
      std::map<std::string, std::pair<double, int>> sums;
      for (size_t i = logs.size() - tail; i < logs.size(); ++i) {
        for (const auto& [name, value] : logs[i]->values) {
          if (name == "lr" || name == "srt_lr") continue;
          sums[name].first += value;
          sums[name].second += 1;
        }
      }
      for (const auto& [name, sum] : sums) {
        absl::StrAppend(&table, "| ", stage, " | ", name, " | ", absl::StrFormat("%.4g", sum.first / sum.second), " |\n");
      }
    }
    return table;
  }

  absl::Status Export() {
    std::vector<bool> filled = FillDefaultStyles();
    // The config records which speakers have a default style; a net built
    // from it receives the trained state.
    model::ModelConfig config = config_;
    for (size_t s = 0; s < filled.size(); ++s) config.speakers[s].has_default_style = filled[s];
    PersonaNet exported(config);
    PERSONA_RETURN_IF_ERROR(model::ImportState(exported, model::ExportState(net_, /*include_training_state=*/true),
                                               /*require_training_state=*/true, "trained model"));
    const std::string dir = (fs::path(options_.out_dir) / kModelDir).string();
    PERSONA_RETURN_IF_ERROR(model::SaveModelDirectory(exported, dir, ModelCard(config)));
    result_.model_dir = dir;
    return absl::OkStatus();
  }

  absl::Status WriteRunConfig() {
    const TrainOptions& o = options_;
    json losses = json::array();
    for (const LossSwitch& loss : result_.losses) {
      losses.push_back({{"loss", loss.name}, {"on", loss.on}, {"reason", loss.reason}});
    }
    json run = {{"persona_version", Version()},
                {"command_line", o.command_line},
                {"options", OptionsFingerprint(o)},
                {"device", o.device},
                {"out_dir", o.out_dir},
                {"checkpoint_every", o.checkpoint_every},
                {"resumed_from_step", result_.resumed_from_step},
                {"model_config", json::parse(model::ConfigToJson(config_))},
                {"data",
                 {{"summary", dataset_summary_},
                  {"clips", set_->coverage().num_clips},
                  {"frames", train_frames_},
                  {"windows", set_->windows().size()},
                  {"speakers", set_->coverage().num_speakers},
                  {"normalisation", normalizer_source_}}},
                {"losses", losses}};
    return WriteStringToFile((fs::path(o.out_dir) / kRunConfigFile).string(), run.dump(2) + "\n");
  }

  TrainOptions options_;
  Clock::time_point start_;
  torch::Device device_{torch::kCPU};
  model::ModelConfig config_;
  std::optional<motion::Normalizer> normalizer_;
  std::string normalizer_source_;
  std::string dataset_summary_;
  std::optional<TrainingSet> set_;
  std::map<int, std::vector<float>> speaker_betas_;
  int64_t train_frames_ = 0;
  PersonaNet net_{nullptr};
  std::map<const void*, std::string> parameter_names_;
  at::Generator generator_;
  std::optional<WindowSampler> sampler1_, sampler2_;
  std::vector<torch::Tensor> stage1_parameters_;
  std::vector<std::vector<torch::Tensor>> cmt_parameters_, srt_parameters_;
  std::unique_ptr<torch::optim::Adam> stage1_optimizer_, cmt_optimizer_, srt_optimizer_;
  TokenCache cache_;
  std::optional<CsvLog> log_;
  bool semantic_on_ = false, contrastive_on_ = false, phoneme_on_ = false, words_on_ = false;
  int64_t global_step_ = 0;
  double elapsed_before_ = 0;
  TrainResult result_;
  // The steps earlier invocations of a resumed run logged (result_.steps
  // holds this one's): the model card sums up the whole run.
  std::vector<StepLog> earlier_steps_;
};

}  // namespace

const std::vector<std::string>& TrainLogColumns() {
  static const std::vector<std::string>* const columns = new std::vector<std::string>{
      "stage",    "step",     "global_step", "elapsed_s", "lr",       "loss",     "rec_geodesic",
      "rec_l1",   "velocity", "acceleration", "commit",   "semantic",  "contrastive", "phoneme", "perplexity",
      "cmt_loss", "cmt_acc",  "srt_loss",    "srt_acc",   "srt_lr", "face_loss"};
  return *columns;
}

absl::StatusOr<TrainResult> RunTraining(const TrainOptions& options) {
  try {
    Trainer trainer(options);
    return trainer.Run();
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("training failed: ", e.what()));
  }
}

}  // namespace persona::train
