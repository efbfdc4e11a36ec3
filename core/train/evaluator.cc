// The evaluation pipeline. This file is the libtorch boundary of
// persona-eval: exceptions from libtorch are caught in RunEvaluation and
// FrechetDistance and become absl::Status.
#include "core/train/evaluator.h"

#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <limits>
#include <optional>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/audio/audio_file.h"
#include "core/audio/features.h"
#include "core/engine/engine.h"
#include "core/engine/offline_stream.h"
#include "core/engine/window_plan.h"
#include "core/model/checkpoint.h"
#include "core/model/generation.h"
#include "core/model/nn/persona_net.h"
#include "core/model/torch_device.h"
#include "core/model/torch_gesture_model.h"
#include "core/motion/smplx_layout.h"
#include "core/train/listening_metrics.h"
#include "core/train/plots.h"
#include "core/util/file_io.h"
#include "core/util/npy.h"
#include "core/util/status_macros.h"

namespace persona::train {
namespace {

namespace fs = std::filesystem;
using model::nn::PersonaNet;
using nlohmann::json;

constexpr int kFeatureDims = motion::kFrameFeatureDims;
constexpr int kProbeStride = 20;
constexpr int kProbeSteps = 300;
constexpr double kProbeLearningRate = 0.01;
constexpr char kCardSection[] = "## Held-out evaluation";
// Listening measures (listening_metrics.h, docs/training.md).
constexpr float kSilenceRms = 0.01f;          // Below it a frame is silent (-40 dBFS).
constexpr int kLongSilenceFrames = 30;        // In-clip silences of at least 1 s ...
constexpr int kSettleFrames = 15;             // ... counted from 0.5 s in.
constexpr double kSilenceCaseSeconds = 10.0;  // The constructed silence case.
constexpr int kSilenceCaseSettleFrames = 30;  // Its first second is not counted.
constexpr int kJoinBandFrames = 8;            // Frames after a locked prefix (quality).
constexpr int kStyleWindowFrames = 48;        // Style probe: 1.6 s windows ...
constexpr int kStyleWindowStride = 8;         // ... every 8 frames (TalkSHOW tails are 2 s).
constexpr int kStyleProbeRuns = 2;            // Generation runs per reference.
const char* const kPartNames[] = {"upper", "hands", "lower", "face"};

// Per-sequence inputs shared by every system under test.
struct Sequence {
  int clip = 0;               // Index into the evaluation TrainingSet / dataset.
  int frames = 0;
  int model_speaker = 0;      // Speaker index the model generates for.
  motion::FeatureSequence truth;  // Un-normalised.
  std::vector<float> audio;   // 16 kHz samples of the sequence.
  std::vector<float> truth_latents;  // Tokens x (4 code_dim).
  std::vector<float> truth_positions;
  std::vector<float> rms;     // Per frame audio RMS.
  // Joint positions of each system's first run, for the skeleton sheet.
  std::vector<std::pair<std::string, std::vector<float>>> sheet_rows;
  std::vector<engine::WordTiming> words;  // From the TextGrid, if any.
};

// What one system produced for one sequence.
struct SystemOutput {
  motion::FeatureSequence features;  // Un-normalised.
  std::vector<float> latents;
};

// Accumulates a system's metrics over sequences (and generation runs).
struct SystemMetrics {
  std::vector<double> chunk_jrmse[5];  // Per part + weighted, per 128-frame chunk.
  double bc_weighted_sum = 0;
  double bc_weight = 0;
  L1Diversity diversity;
  std::vector<float> latents;
  // Listening measure -> one value per sequence, in sequence order (NaN:
  // not defined for that sequence).
  std::map<std::string, std::vector<double>> listening;
};

constexpr double kUndefined = std::numeric_limits<double>::quiet_NaN();
double OrUndefined(const std::optional<double>& value) { return value ? *value : kUndefined; }
absl::Span<const int> UpperJoints() { return motion::PartJoints(motion::BodyPart::kUpper); }

// "baseline: mean pose" -> "mean pose".
std::string ShortName(const std::string& row) {
  const std::string prefix = "baseline: ";
  return row.rfind(prefix, 0) == 0 ? row.substr(prefix.size()) : row;
}

MetricValue Value(double mean, double std = 0) { return {true, mean, std, ""}; }
MetricValue Missing(std::string note) { return {false, 0, 0, std::move(note)}; }

std::pair<double, double> MeanStd(const std::vector<double>& values) {
  if (values.empty()) return {0, 0};
  double mean = 0;
  for (double v : values) mean += v;
  mean /= values.size();
  double var = 0;
  for (double v : values) var += (v - mean) * (v - mean);
  return {mean, values.size() > 1 ? std::sqrt(var / (values.size() - 1)) : 0.0};
}

// Columns [first, first + count) of rows of `dims` values.
std::vector<float> Columns(const std::vector<float>& rows, int dims, int first, int count) {
  std::vector<float> out;
  out.reserve(rows.size() / dims * count);
  for (size_t r = 0; r + dims <= rows.size(); r += dims) {
    out.insert(out.end(), rows.begin() + r + first, rows.begin() + r + first + count);
  }
  return out;
}

torch::Tensor FromFloats(const float* data, std::vector<int64_t> shape) {
  return torch::from_blob(const_cast<float*>(data), shape, torch::kFloat32).clone();
}

class Evaluator {
 public:
  explicit Evaluator(EvalOptions options) : options_(std::move(options)) {}

  absl::StatusOr<EvalReport> Run() {
    PERSONA_RETURN_IF_ERROR(Load());
    report_.model_dir = options_.model_dir;
    PERSONA_RETURN_IF_ERROR(PrepareSequences());
    // Systems: reconstruction, generation runs per profile, baselines.
    SystemMetrics truth_metrics, reconstruction, mean_pose;
    std::vector<SystemMetrics> replays(kReplayOffsets);  // [0] is the baseline.
    std::vector<SystemMetrics> generation(options_.generation_runs), low_latency(options_.generation_runs),
        live(options_.generation_runs);
    L1Diversity truth_diversity;
    double truth_bc_sum = 0, truth_bc_weight = 0;
    for (Sequence& sequence : sequences_) {
      truth_diversity.Add(sequence.truth_positions, sequence.frames);
      if (auto bc = SequenceBc(sequence, sequence.truth_positions)) {
        truth_bc_sum += *bc * Weight(sequence);
        truth_bc_weight += Weight(sequence);
      }
      ScoreListening(sequence, sequence.truth, sequence.truth_positions, &truth_metrics);
      sequence.sheet_rows.push_back({"real capture", sequence.truth_positions});
      SystemOutput reconstructed = Reconstruct(sequence);
      PERSONA_RETURN_IF_ERROR(WriteGenerated(
          sequence, "reconstruction",
          motion::FeaturesToClip(reconstructed.features, eval_data_->clips()[sequence.clip].origin,
                                 eval_data_->clips()[sequence.clip].motion.betas)));
      Score(sequence, reconstructed, &reconstruction);
      Score(sequence, Encode(sequence, MeanPose(sequence)), &mean_pose);
      for (int k = 0; k < kReplayOffsets; ++k) {
        Score(sequence, Encode(sequence, Replay(sequence, k)), &replays[k]);
      }
      for (auto [profile, systems] : {std::pair{&quality_profile_, &generation},
                                      std::pair{&low_latency_profile_, &low_latency}, std::pair{&live_profile_, &live}}) {
        PERSONA_ASSIGN_OR_RETURN(std::vector<motion::MotionClip> runs,
                                 GenerateRuns(sequence, *profile, sequence.audio, sequence.words));
        PERSONA_RETURN_IF_ERROR(WriteGenerated(sequence, std::string(profile->name()), runs.front()));
        sequence.sheet_rows.push_back({absl::StrCat("generated, ", profile->name()),
                                       MetricJointPositions(runs.front(), options_.bc.zero_global_orient)});
        for (int run = 0; run < options_.generation_runs; ++run) {
          Score(sequence, Encode(sequence, motion::ClipToFeatures(runs[run])), &(*systems)[run]);
        }
        PERSONA_RETURN_IF_ERROR(ScoreSilenceCase(sequence, *profile, systems));
      }
    }
    std::vector<float> truth_latents;
    for (const Sequence& s : sequences_) truth_latents.insert(truth_latents.end(), s.truth_latents.begin(), s.truth_latents.end());

    const std::optional<double> truth_bc =
        truth_bc_weight > 0 ? std::optional<double>(truth_bc_sum / truth_bc_weight) : std::nullopt;
    EvalRow truth;
    truth.name = kGroundTruthRow;
    for (const std::string& name : EvalMetricNames()) truth.metrics[name] = Missing("reference");
    truth.metrics["jrmse"] = truth.metrics["jrmse_upper"] = truth.metrics["jrmse_hands"] =
        truth.metrics["jrmse_lower"] = truth.metrics["jrmse_face"] = Value(0);
    truth.metrics["fgd"] = Value(0);
    for (const std::string& name : PartFgdNames()) truth.metrics[name] = Value(0);
    truth.metrics["bc"] = truth_bc ? Value(*truth_bc) : Missing("no audio onsets");
    truth.metrics["nbc"] = truth_bc ? Value(1) : Missing("no BC");
    truth.metrics["l1div"] = Value(truth_diversity.Value());
    SummariseListening({&truth_metrics}, &truth);
    report_.rows.push_back(truth);
    PERSONA_ASSIGN_OR_RETURN(EvalRow rec_row, Summarise(kReconstructionRow, {&reconstruction}, truth_latents, truth_bc));
    report_.rows.push_back(rec_row);
    for (auto [name, systems] : {std::pair{kGenerationRow, &generation}, std::pair{kLowLatencyRow, &low_latency},
                                 std::pair{kLiveRow, &live}}) {
      std::vector<const SystemMetrics*> runs;
      for (const SystemMetrics& g : *systems) runs.push_back(&g);
      PERSONA_ASSIGN_OR_RETURN(EvalRow gen_row, Summarise(name, runs, truth_latents, truth_bc));
      report_.rows.push_back(gen_row);
    }
    PERSONA_ASSIGN_OR_RETURN(EvalRow mean_row, Summarise(kMeanPoseRow, {&mean_pose}, truth_latents, truth_bc));
    report_.rows.push_back(mean_row);
    PERSONA_ASSIGN_OR_RETURN(EvalRow replay_row, Summarise(kReplayRow, {&replays[0]}, truth_latents, truth_bc));
    report_.rows.push_back(replay_row);
    std::vector<const SystemMetrics*> offsets;
    for (const SystemMetrics& r : replays) offsets.push_back(&r);
    PERSONA_ASSIGN_OR_RETURN(EvalRow offsets_row, Summarise(kReplayOffsetsRow, offsets, truth_latents, truth_bc));
    report_.rows.push_back(offsets_row);
    Compare();
    PsiDiagnostic();
    PERSONA_RETURN_IF_ERROR(RunProbe());
    PERSONA_RETURN_IF_ERROR(RunStyleProbe());
    PERSONA_RETURN_IF_ERROR(WriteOutputs());
    return report_;
  }

  // ---------------------------------------------------------------- loading

  absl::Status Load() {
    if (options_.generation_runs < 1) return absl::InvalidArgumentError("generation_runs must be >= 1");
    if (options_.update_model_card && !options_.decoding_overrides.empty()) {
      return absl::InvalidArgumentError(
          "decoding overrides and updating the model card do not mix: the card would report settings the model "
          "does not use (set them in the model's config.json instead)");
    }
    PERSONA_ASSIGN_OR_RETURN(device_, model::ParseTorchDevice(options_.device));
    PERSONA_ASSIGN_OR_RETURN(net_, model::LoadPersonaNetDirectory(options_.model_dir));
    net_->to(device_);
    net_->eval();
    fgd_net_ = net_;
    if (!options_.fgd_model_dir.empty()) {
      absl::StatusOr<PersonaNet> fgd_net = model::LoadPersonaNetDirectory(options_.fgd_model_dir);
      if (!fgd_net.ok()) {
        return absl::Status(fgd_net.status().code(),
                            absl::StrCat("FGD encoder model: ", fgd_net.status().message()));
      }
      fgd_net_ = *std::move(fgd_net);
      const model::ModelConfig& own = net_->config();
      const model::ModelConfig& other = fgd_net_->config();
      if (other.window_frames != own.window_frames || other.downsample_factor() != own.downsample_factor()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "FGD encoder model ", options_.fgd_model_dir, " encodes ", other.window_frames, "-frame windows into ",
            other.downsample_factor(), "-frame tokens; the evaluated model uses ", own.window_frames, " and ",
            own.downsample_factor()));
      }
      fgd_net_->to(device_);
      fgd_net_->eval();
    }
    model::ModelLoadOptions load;
    load.device = options_.device;
    PERSONA_ASSIGN_OR_RETURN(std::unique_ptr<model::GestureModel> served, model::LoadGestureModel(options_.model_dir, load));
    decoding_ = served->config().generation;
    PERSONA_RETURN_IF_ERROR(model::ApplyDecodingOverrides(options_.decoding_overrides, &decoding_));
    // Generation runs through the serving engine, as a client's stream would.
    engine::EngineOptions engine_options;
    engine_options.max_sessions = 4 * std::max(1, options_.generation_runs);
    PERSONA_ASSIGN_OR_RETURN(engine_, engine::Engine::Create(std::move(served), engine_options, nullptr));
    quality_profile_ = engine_->Profile(engine::ProfileKind::kQuality);
    low_latency_profile_ = engine_->Profile(engine::ProfileKind::kLowLatency);
    live_profile_ = engine_->Profile(engine::ProfileKind::kLive);
    for (engine::StreamProfile* profile : {&quality_profile_, &low_latency_profile_, &live_profile_}) {
      PERSONA_RETURN_IF_ERROR(model::ApplyDecodingOverrides(options_.decoding_overrides, &profile->decoding));
    }
    const model::ModelConfig config = net_->config();
    auto mean = net_->normalizer_mean.to(torch::kCPU).contiguous();
    auto std = net_->normalizer_std.to(torch::kCPU).contiguous();
    PERSONA_ASSIGN_OR_RETURN(
        motion::Normalizer normalizer,
        motion::Normalizer::FromMeanStd(absl::MakeConstSpan(mean.data_ptr<float>(), kFeatureDims),
                                        absl::MakeConstSpan(std.data_ptr<float>(), kFeatureDims)));
    normalizer_.emplace(std::move(normalizer));

    PERSONA_ASSIGN_OR_RETURN(data::Beat2Dataset train, OpenDataset(options_.data, /*held_out=*/false));
    PERSONA_ASSIGN_OR_RETURN(data::Beat2Dataset held_out, OpenDataset(options_.data, /*held_out=*/true));
    // Speakers the model does not know still need an index for the probe's
    // labels; they generate as the model's default speaker.
    data_config_ = config;
    for (const data::Beat2Dataset* dataset : {&train, &held_out}) {
      for (const model::SpeakerEntry& speaker : SpeakersOf(*dataset)) {
        if (data_config_.SpeakerIndex(speaker.id) < 0) data_config_.speakers.push_back(speaker);
      }
    }
    PERSONA_ASSIGN_OR_RETURN(TrainingSet train_set,
                             TrainingSet::CreateForEvaluation(train, *normalizer_, data_config_, kProbeStride));
    PERSONA_ASSIGN_OR_RETURN(TrainingSet eval_set,
                             TrainingSet::CreateForEvaluation(held_out, *normalizer_, data_config_, kProbeStride));
    train_set_.emplace(std::move(train_set));
    eval_set_.emplace(std::move(eval_set));
    train_data_.emplace(std::move(train));
    eval_data_.emplace(std::move(held_out));
    if (train_data_->clips().empty()) return absl::InvalidArgumentError("no training clips for the baselines");

    if (!options_.mean_velocity.empty()) {
      PERSONA_ASSIGN_OR_RETURN(NpyArray array, ReadNpyFile(options_.mean_velocity));
      PERSONA_ASSIGN_OR_RETURN(std::vector<float> values, array.ToFloats());
      if (values.size() != static_cast<size_t>(motion::kNumJoints)) {
        return absl::InvalidArgumentError(absl::StrCat(options_.mean_velocity, ": ", values.size(),
                                                       " values, expected ", motion::kNumJoints));
      }
      mean_velocity_ = std::move(values);
      mean_velocity_source_ = absl::StrCat("BEAT2 mean joint velocity from ", options_.mean_velocity);
    }
    return absl::OkStatus();
  }

  std::string AudioPath(const data::Beat2Clip& clip) const {
    if (!options_.data.motion_npz.empty()) return options_.data.audio;
    return (fs::path(options_.data.data_dir) / "wave16k" / (clip.id + ".wav")).string();
  }

  absl::Status PrepareSequences() {
    const int window = net_->config().window_frames;
    const std::vector<data::Beat2Clip>& clips = eval_data_->clips();
    std::vector<float> all_positions;
    int all_frames = 0;
    for (size_t c = 0; c < clips.size(); ++c) {
      const data::Beat2Clip& clip = clips[c];
      if (clip.num_frames < window) {
        report_.notes.push_back(absl::StrCat(clip.id, ": ", clip.num_frames, " held-out frames, shorter than a ",
                                             window, "-frame window: skipped"));
        continue;
      }
      Sequence sequence;
      sequence.clip = static_cast<int>(c);
      sequence.frames = clip.num_frames;
      const int speaker = net_->config().SpeakerIndex(absl::StrCat(clip.speaker_id));
      sequence.model_speaker = speaker >= 0 ? speaker : net_->config().SpeakerIndex(net_->config().default_speaker_id);
      sequence.truth = clip.features;
      PERSONA_ASSIGN_OR_RETURN(std::vector<float> samples, audio::LoadMono16k(AudioPath(clip)));
      const int64_t begin = audio::MotionFrameStartSample(clip.begin_frame);
      const int64_t end = std::min<int64_t>(static_cast<int64_t>(samples.size()),
                                            audio::MotionFrameStartSample(clip.begin_frame + clip.num_frames));
      sequence.audio.assign(samples.begin() + std::min<int64_t>(begin, end), samples.begin() + end);
      sequence.truth_positions = Positions(clip.features, clip);
      sequence.rms = FrameRms(sequence.audio, sequence.frames);
      sequence.words = WordTimings(clip);
      all_positions.insert(all_positions.end(), sequence.truth_positions.begin(), sequence.truth_positions.end());
      all_frames += sequence.frames;
      sequences_.push_back(std::move(sequence));
    }
    if (sequences_.empty()) return absl::InvalidArgumentError("no held-out sequence is long enough to evaluate");
    PERSONA_RETURN_IF_ERROR(FitMouthReadout());
    if (mean_velocity_.empty()) {
      mean_velocity_ = MeanJointSpeeds(all_positions, all_frames, options_.bc.frame_rate_hz);
      for (float& v : mean_velocity_) v = std::max(v, 1e-6f);
      mean_velocity_source_ = "mean joint speed of the held-out ground truth (no --mean_vel file given)";
    }
    report_.notes.push_back(absl::StrCat("BC velocity normaliser: ", mean_velocity_source_));
    report_.notes.push_back(absl::StrCat("FGD encoder: ", options_.fgd_model_dir.empty()
                                                               ? std::string("the evaluated model's own RVQ-VAE")
                                                               : absl::StrCat("the RVQ-VAE of ", options_.fgd_model_dir)));
    report_.notes.push_back(absl::StrCat("Generation decoding: ", model::DecodingToString(decoding_),
                                         options_.decoding_overrides.empty() ? " (the model's)" : " (overridden)"));
    for (Sequence& sequence : sequences_) {
      report_.sequence_names.push_back(eval_data_->clips()[sequence.clip].id);
      report_.sequences += 1;
      report_.frames += sequence.frames;
      sequence.truth_latents = Encode(sequence, sequence.truth).latents;
    }
    return absl::OkStatus();
  }

  std::vector<float> Positions(const motion::FeatureSequence& features, const data::Beat2Clip& clip) const {
    motion::MotionClip motion = motion::FeaturesToClip(features, clip.origin, clip.motion.betas);
    return MetricJointPositions(motion, options_.bc.zero_global_orient);
  }

  // The clip's TextGrid words as timings from its first frame: runs of
  // frames with the same word.
  std::vector<engine::WordTiming> WordTimings(const data::Beat2Clip& clip) const {
    std::vector<engine::WordTiming> words;
    if (!clip.has_text) return words;
    for (int t = 0; t < clip.num_frames;) {
      const int32_t id = clip.word_ids[t];
      int end = t + 1;
      while (end < clip.num_frames && clip.word_ids[end] == id) ++end;
      if (id > 0) {
        words.push_back({eval_data_->vocabulary()[id], static_cast<double>(t) / motion::kFrameRateHz,
                         static_cast<double>(end) / motion::kFrameRateHz});
      }
      t = end;
    }
    return words;
  }

  // The mouth read-out, fitted on the real training frames and their audio.
  absl::Status FitMouthReadout() {
    std::vector<motion::MotionClip> clips;
    std::vector<std::vector<float>> rms;
    for (const data::Beat2Clip& clip : train_data_->clips()) {
      if (clip.motion.num_frames != clip.num_frames) continue;  // Raw motion not kept.
      PERSONA_ASSIGN_OR_RETURN(std::vector<float> samples, audio::LoadMono16k(AudioPath(clip)));
      const int64_t begin = std::min<int64_t>(audio::MotionFrameStartSample(clip.begin_frame), samples.size());
      rms.push_back(FrameRms(absl::MakeConstSpan(samples).subspan(begin), clip.num_frames));
      clips.push_back(clip.motion);
    }
    std::vector<const motion::MotionClip*> pointers;
    for (const motion::MotionClip& clip : clips) pointers.push_back(&clip);
    absl::StatusOr<MouthReadout> readout = MouthReadout::Fit(pointers, rms);
    if (readout.ok()) {
      mouth_readout_.emplace(std::move(*readout));
    } else {
      report_.notes.push_back(absl::StrCat("mouth read-out not available: ", readout.status().message()));
    }
    return absl::OkStatus();
  }

  double Weight(const Sequence& s) const { return std::max(0, s.frames - 2 * options_.bc.trim_frames); }

  std::optional<double> SequenceBc(const Sequence& s, const std::vector<float>& positions) const {
    return BeatConsistency(positions, s.frames, s.audio, mean_velocity_, options_.bc);
  }

  // ----------------------------------------------------- RVQ-VAE passes

  // Window starts covering [0, frames): every W frames, the last aligned to
  // the end.
  std::vector<int> CoveringStarts(int frames) const {
    const int window = net_->config().window_frames;
    std::vector<int> starts;
    for (int s = 0; s + window <= frames; s += window) starts.push_back(s);
    if (starts.back() + window < frames) starts.push_back(frames - window);
    return starts;
  }

  // The RVQ-VAE (eval mode) over the covering windows of `features`
  // (un-normalised) with the sequence's audio: the reconstruction and the
  // encoder latents (tokens in the overlap of the last window dropped).
  SystemOutput RvqPass(PersonaNet& net, const Sequence& sequence, const motion::FeatureSequence& features,
                       bool want_reconstruction) {
    torch::NoGradGuard no_grad;
    const TrainingClip& clip = eval_set_->clips()[sequence.clip];
    const model::ModelConfig& config = net->config();
    const int window = config.window_frames, down = config.downsample_factor();
    const std::vector<int> starts = CoveringStarts(sequence.frames);
    const int64_t batch = static_cast<int64_t>(starts.size());
    auto motion = torch::empty({batch, window, kFeatureDims});
    auto audio = torch::empty({batch, window, audio::kFrameFeatureDims});
    auto words = torch::zeros({batch, window}, torch::kLong);
    std::vector<torch::Tensor> mels;
    for (int64_t b = 0; b < batch; ++b) {
      motion[b].copy_(FromFloats(features.Frame(starts[b]), {window, kFeatureDims}));
      audio[b].copy_(FromFloats(clip.audio_features.data() + static_cast<size_t>(starts[b]) * audio::kFrameFeatureDims,
                                {window, audio::kFrameFeatureDims}));
      for (int t = 0; t < window; ++t) words[b][t] = clip.word_ids[starts[b] + t];
      if (config.speech.kind == "whisper_base") {
        std::vector<float> mel = ClipMelRows(clip, starts[b], window);
        mels.push_back(torch::tensor(mel).view({-1, audio::kNumMels}));
      }
    }
    auto& rvq = net->rvq();
    torch::Tensor mel = mels.empty() ? torch::Tensor() : torch::stack(mels).to(device_);
    // Each net normalises with its own statistics.
    model::nn::RvqForward out = rvq->forward(net->SplitParts(net->Normalize(motion.to(device_))), audio.to(device_), mel,
                                             clip.has_text ? words.to(device_) : torch::Tensor(), torch::Tensor());
    SystemOutput result;
    auto latents = torch::cat(out.latents, -1).to(torch::kCPU).contiguous();  // (B, T', 4 D)
    const int64_t tokens = latents.size(1), dims = latents.size(2);
    int covered = 0;
    for (int64_t b = 0; b < batch; ++b) {
      for (int64_t k = 0; k < tokens; ++k) {
        if (starts[b] + k * down < covered) continue;
        const float* row = latents[b][k].data_ptr<float>();
        result.latents.insert(result.latents.end(), row, row + dims);
      }
      covered = starts[b] + window;
    }
    if (want_reconstruction) {
      auto decoded = net->Denormalize(net->JoinParts(out.reconstruction)).to(torch::kCPU).contiguous();
      result.features.num_frames = sequence.frames;
      result.features.values.assign(static_cast<size_t>(sequence.frames) * kFeatureDims, 0.0f);
      for (int64_t b = 0; b < batch; ++b) {
        std::copy_n(decoded[b].data_ptr<float>(), window * kFeatureDims, result.features.Frame(starts[b]));
      }
    }
    return result;
  }

  SystemOutput Reconstruct(const Sequence& sequence) {
    SystemOutput output = RvqPass(net_, sequence, sequence.truth, /*want_reconstruction=*/true);
    output.latents = RvqPass(fgd_net_, sequence, output.features, false).latents;
    return output;
  }

  SystemOutput Encode(const Sequence& sequence, motion::FeatureSequence features) {
    SystemOutput output;
    output.latents = RvqPass(fgd_net_, sequence, features, false).latents;
    output.features = std::move(features);
    return output;
  }

  // ------------------------------------------------------------ baselines

  motion::FeatureSequence MeanPose(const Sequence& sequence) const {
    std::vector<double> mean(kFeatureDims, 0.0);
    int64_t frames = 0;
    for (const data::Beat2Clip& clip : train_data_->clips()) {
      for (int t = 0; t < clip.features.num_frames; ++t) {
        for (int d = 0; d < kFeatureDims; ++d) mean[d] += clip.features.Frame(t)[d];
      }
      frames += clip.features.num_frames;
    }
    motion::FeatureSequence held;
    held.num_frames = sequence.frames;
    held.values.resize(static_cast<size_t>(sequence.frames) * kFeatureDims);
    for (int t = 0; t < sequence.frames; ++t) {
      for (int d = 0; d < kFeatureDims; ++d) held.Frame(t)[d] = static_cast<float>(mean[d] / frames);
    }
    return held;
  }

  // The first training clip of the sequence's speaker (else the first
  // training clip), looped if shorter, from frame offset/kReplayOffsets of
  // its length (offset 0: its first frame, the baseline).
  motion::FeatureSequence Replay(const Sequence& sequence, int offset) const {
    const int speaker = eval_data_->clips()[sequence.clip].speaker_id;
    const data::Beat2Clip* source = &train_data_->clips().front();
    for (const data::Beat2Clip& clip : train_data_->clips()) {
      if (clip.speaker_id == speaker) {
        source = &clip;
        break;
      }
    }
    motion::FeatureSequence replay;
    replay.num_frames = sequence.frames;
    replay.values.resize(static_cast<size_t>(sequence.frames) * kFeatureDims);
    const int length = source->features.num_frames;
    const int start = static_cast<int>(static_cast<int64_t>(length) * offset / kReplayOffsets);
    for (int t = 0; t < sequence.frames; ++t) {
      std::copy_n(source->features.Frame((start + t) % length), kFeatureDims, replay.Frame(t));
    }
    return replay;
  }

  // ----------------------------------------------------------- generation

  // Runs of the served engine over `samples` with `profile`: one stream
  // per run (its own seed), all at once so the worker batches them.
  // `style` conditions every run (empty: the speaker's own style); `runs`
  // defaults to options_.generation_runs.
  absl::StatusOr<std::vector<motion::MotionClip>> GenerateRuns(const Sequence& sequence,
                                                               const engine::StreamProfile& profile,
                                                               const std::vector<float>& samples,
                                                               const std::vector<engine::WordTiming>& words,
                                                               const std::vector<model::StyleReference>& style = {},
                                                               int runs = 0) {
    const int count = runs > 0 ? runs : options_.generation_runs;
    std::vector<engine::OfflineStream> streams(count);
    for (int run = 0; run < count; ++run) {
      streams[run].samples_16k = samples;
      streams[run].words = words;
      streams[run].style_references = style;
      streams[run].speaker_index = sequence.model_speaker;
      streams[run].profile = profile;
      streams[run].seed = (options_.seed + 7919ULL * static_cast<uint64_t>(run)) * 1000003ULL +
                          static_cast<uint64_t>(sequence.clip);
    }
    PERSONA_ASSIGN_OR_RETURN(std::vector<std::vector<engine::OutputFrame>> outputs,
                             engine::RunOfflineStreams(*engine_, streams));
    std::vector<motion::MotionClip> clips;
    for (const std::vector<engine::OutputFrame>& frames : outputs) {
      motion::MotionClip clip = motion::ZeroMotionClip(static_cast<int>(frames.size()));
      clip.betas = eval_data_->clips()[sequence.clip].motion.betas;
      for (size_t t = 0; t < frames.size(); ++t) {
        std::copy(frames[t].poses.begin(), frames[t].poses.end(), clip.poses.begin() + t * motion::kPoseDims);
        std::copy(frames[t].expressions.begin(), frames[t].expressions.end(),
                  clip.expressions.begin() + t * motion::kNumExpressions);
        std::copy(frames[t].transl.begin(), frames[t].transl.end(), clip.trans.begin() + t * 3);
      }
      clips.push_back(std::move(clip));
    }
    return clips;
  }

  // With an output directory, a system's motion as a BEAT2 npz
  // (generated/<clip>_<system>.npz: the reconstruction, and each profile's
  // first generation run), to look at beside the truth.
  absl::Status WriteGenerated(const Sequence& sequence, const std::string& profile, const motion::MotionClip& clip) {
    if (options_.out_dir.empty()) return absl::OkStatus();
    const fs::path dir = fs::path(options_.out_dir) / "generated";
    std::error_code error;
    fs::create_directories(dir, error);
    if (error) return absl::PermissionDeniedError(absl::StrCat(dir.string(), ": ", error.message()));
    return motion::WriteBeat2Npz(
        (dir / absl::StrCat(eval_data_->clips()[sequence.clip].id, "_", profile, ".npz")).string(), clip);
  }

  // The constructed silence case: the sequence's audio with 10 s of digital
  // silence inserted at its middle. Upper-body speed (and jaw speed) in the
  // silence, from its second second on, over that in the speech frames.
  absl::Status ScoreSilenceCase(const Sequence& sequence, const engine::StreamProfile& profile,
                                std::vector<SystemMetrics>* runs) {
    const int half = sequence.frames / 2;
    const int64_t split = audio::MotionFrameStartSample(half);
    const int silence_frames = static_cast<int>(kSilenceCaseSeconds * motion::kFrameRateHz);
    std::vector<float> samples(sequence.audio.begin(), sequence.audio.begin() + std::min<int64_t>(split, sequence.audio.size()));
    samples.resize(samples.size() + audio::MotionFrameStartSample(silence_frames), 0.0f);
    samples.insert(samples.end(), sequence.audio.begin() + std::min<int64_t>(split, sequence.audio.size()), sequence.audio.end());
    std::vector<engine::WordTiming> words;
    for (engine::WordTiming word : sequence.words) {
      if (word.start_seconds >= half / 30.0) {
        word.start_seconds += kSilenceCaseSeconds;
        word.end_seconds += kSilenceCaseSeconds;
      }
      words.push_back(word);
    }
    PERSONA_ASSIGN_OR_RETURN(std::vector<motion::MotionClip> clips, GenerateRuns(sequence, profile, samples, words));
    for (int run = 0; run < options_.generation_runs; ++run) {
      const motion::MotionClip& clip = clips[run];
      const int frames = clip.num_frames;
      const std::vector<float> rms = FrameRms(samples, frames);
      std::vector<uint8_t> silence(frames, 0), speech = SpeechFrames(rms, kSilenceRms);
      for (int t = half; t < std::min(frames, half + silence_frames + kSettleFrames); ++t) {
        speech[t] = 0;
        if (t >= half + kSilenceCaseSettleFrames && t < half + silence_frames) silence[t] = 1;
      }
      const std::vector<float> positions = MetricJointPositions(clip, options_.bc.zero_global_orient);
      const double speech_speed = MeanJointSpeed(positions, frames, UpperJoints(), motion::kFrameRateHz, speech);
      const double silence_speed = MeanJointSpeed(positions, frames, UpperJoints(), motion::kFrameRateHz, silence);
      (*runs)[run].listening["silence10_speed_ratio"].push_back(speech_speed > 0 ? silence_speed / speech_speed
                                                                                  : kUndefined);
      const std::vector<float> jaw = JawOpening(clip);
      auto jaw_speed = [&](const std::vector<uint8_t>& mask) {
        double sum = 0;
        int count = 0;
        for (int t = 0; t + 1 < frames; ++t) {
          if (!mask[t]) continue;
          sum += std::abs(jaw[t + 1] - jaw[t]) * motion::kFrameRateHz;
          ++count;
        }
        return count > 0 ? sum / count : 0.0;
      };
      const double speech_jaw = jaw_speed(speech);
      (*runs)[run].listening["silence10_jaw_ratio"].push_back(speech_jaw > 0 ? jaw_speed(silence) / speech_jaw
                                                                              : kUndefined);
    }
    return absl::OkStatus();
  }

  // Frames where window k >= 1 of `profile` hands over: quality, the
  // kJoinBandFrames frames after its locked prefix; low latency, its
  // crossfade; live, the two frames whose acceleration spans the first new
  // frame (one before it and itself).
  std::vector<uint8_t> JoinBand(const engine::StreamProfile& profile, int frames) const {
    const engine::WindowPlan& plan = profile.plan;
    std::vector<uint8_t> band(frames, 0);
    for (int64_t k = 1; plan.WindowStart(k) < frames; ++k) {
      const int64_t prefix_end = plan.WindowStart(k) + static_cast<int64_t>(plan.locked_prefix_tokens()) * plan.downsample;
      int64_t begin = prefix_end, end = prefix_end + kJoinBandFrames;
      if (profile.kind == engine::ProfileKind::kLowLatency) {
        begin = plan.ContributionBegin(k);
        end = begin + plan.crossfade_frames;
      } else if (profile.kind == engine::ProfileKind::kLive) {
        begin = plan.ContributionBegin(k) - 1;
        end = begin + 2;
      }
      for (int64_t t = std::max<int64_t>(begin, 0); t < std::min<int64_t>(end, frames); ++t) band[t] = 1;
    }
    return band;
  }

  // The listening measures of one system's output for one sequence.
  void ScoreListening(const Sequence& sequence, const motion::FeatureSequence& features,
                      const std::vector<float>& positions, SystemMetrics* metrics) {
    const data::Beat2Clip& source = eval_data_->clips()[sequence.clip];
    const motion::MotionClip clip = motion::FeaturesToClip(features, source.origin, source.motion.betas);
    const int frames = sequence.frames;
    auto& m = metrics->listening;
    m["jaw_rms_r"].push_back(OrUndefined(PearsonR(JawOpening(clip), sequence.rms)));
    m["mouth_r"].push_back(mouth_readout_ ? OrUndefined(PearsonR(mouth_readout_->Apply(clip), sequence.rms)) : kUndefined);
    std::optional<BeatAlignment> beats =
        BeatAlignmentGain(positions, frames, sequence.audio, mean_velocity_, options_.bc);
    m["beat_gain"].push_back(beats ? beats->gain : kUndefined);
    m["jitter_upper"].push_back(OrUndefined(Jitter(positions, frames, UpperJoints(), motion::kFrameRateHz)));
    m["jitter_hands"].push_back(OrUndefined(Jitter(positions, frames, motion::PartJoints(motion::BodyPart::kHands), motion::kFrameRateHz)));
    m["jitter_lower"].push_back(OrUndefined(Jitter(positions, frames, motion::PartJoints(motion::BodyPart::kLower), motion::kFrameRateHz)));
    m["wrist_3_8hz"].push_back(OrUndefined(WristBandPowerShare(positions, frames, motion::kFrameRateHz)));
    m["join_quality"].push_back(OrUndefined(BandAccelerationRatio(positions, frames, UpperJoints(),
                                                                  motion::kFrameRateHz,
                                                                  JoinBand(quality_profile_, frames), 0, frames)));
    m["join_low_latency"].push_back(OrUndefined(BandAccelerationRatio(
        positions, frames, UpperJoints(), motion::kFrameRateHz, JoinBand(low_latency_profile_, frames), 0, frames)));
    m["join_live"].push_back(OrUndefined(BandAccelerationRatio(positions, frames, UpperJoints(), motion::kFrameRateHz,
                                                               JoinBand(live_profile_, frames), 0, frames)));
    const std::vector<uint8_t> silence = LongSilenceFrames(sequence.rms, kSilenceRms, kLongSilenceFrames, kSettleFrames);
    const double speech_speed = MeanJointSpeed(positions, frames, UpperJoints(), motion::kFrameRateHz,
                                               SpeechFrames(sequence.rms, kSilenceRms));
    const bool any_silence = std::find(silence.begin(), silence.end(), 1) != silence.end();
    m["silence_speed_ratio"].push_back(
        any_silence && speech_speed > 0
            ? MeanJointSpeed(positions, frames, UpperJoints(), motion::kFrameRateHz, silence) / speech_speed
            : kUndefined);
  }

  // -------------------------------------------------------------- scoring

  void Score(const Sequence& sequence, const SystemOutput& output, SystemMetrics* metrics) {
    const int window = net_->config().window_frames;
    for (int start = 0; start < sequence.frames; start += window) {
      const int length = std::min(window, sequence.frames - start);
      motion::FeatureSequence a, b;
      a.num_frames = b.num_frames = length;
      a.values.assign(output.features.Frame(start), output.features.Frame(start) + length * kFeatureDims);
      b.values.assign(sequence.truth.Frame(start), sequence.truth.Frame(start) + length * kFeatureDims);
      PartErrors errors = Jrmse(a, b);
      for (int p = 0; p < 4; ++p) metrics->chunk_jrmse[p].push_back(errors.part[p]);
      metrics->chunk_jrmse[4].push_back(errors.weighted);
    }
    const std::vector<float> positions = Positions(output.features, eval_data_->clips()[sequence.clip]);
    if (auto bc = SequenceBc(sequence, positions)) {
      metrics->bc_weighted_sum += *bc * Weight(sequence);
      metrics->bc_weight += Weight(sequence);
    }
    metrics->diversity.Add(positions, sequence.frames);
    metrics->latents.insert(metrics->latents.end(), output.latents.begin(), output.latents.end());
    ScoreListening(sequence, output.features, positions, metrics);
  }

  // One row from one or more runs: JRMSE mean/std over chunks of all runs,
  // the other metrics mean/std over runs.
  absl::StatusOr<EvalRow> Summarise(const std::string& name, const std::vector<const SystemMetrics*>& runs,
                                    const std::vector<float>& truth_latents, std::optional<double> truth_bc) {
    EvalRow row;
    row.name = name;
    const char* const jrmse_names[5] = {"jrmse_upper", "jrmse_hands", "jrmse_lower", "jrmse_face", "jrmse"};
    for (int p = 0; p < 5; ++p) {
      std::vector<double> all;
      for (const SystemMetrics* run : runs) all.insert(all.end(), run->chunk_jrmse[p].begin(), run->chunk_jrmse[p].end());
      auto [mean, std] = MeanStd(all);
      row.metrics[jrmse_names[p]] = Value(mean, std);
    }
    std::vector<double> fgd, bc, nbc, div;
    std::vector<std::vector<double>> part_fgd(model::nn::kNumParts);
    const int code_dim = fgd_net_->config().rvq.code_dim, dims = model::nn::kNumParts * code_dim;
    for (const SystemMetrics* run : runs) {
      PERSONA_ASSIGN_OR_RETURN(double distance, FrechetDistance(truth_latents, run->latents, dims));
      fgd.push_back(distance);
      for (int part = 0; part < model::nn::kNumParts; ++part) {
        PERSONA_ASSIGN_OR_RETURN(double part_distance,
                                 FrechetDistance(Columns(truth_latents, dims, part * code_dim, code_dim),
                                                 Columns(run->latents, dims, part * code_dim, code_dim), code_dim));
        part_fgd[part].push_back(part_distance);
      }
      if (run->bc_weight > 0) {
        bc.push_back(run->bc_weighted_sum / run->bc_weight);
        if (truth_bc && *truth_bc > 0) nbc.push_back(bc.back() / *truth_bc);
      }
      div.push_back(run->diversity.Value());
    }
    auto put = [&row](const char* key, const std::vector<double>& values, const char* missing) {
      if (values.empty()) {
        row.metrics[key] = Missing(missing);
      } else {
        auto [mean, std] = MeanStd(values);
        row.metrics[key] = Value(mean, std);
      }
    };
    put("fgd", fgd, "");
    for (int part = 0; part < model::nn::kNumParts; ++part) put(PartFgdNames()[part].c_str(), part_fgd[part], "");
    put("bc", bc, "no audio onsets");
    put("nbc", nbc, "no ground-truth BC");
    put("l1div", div, "");
    SummariseListening(runs, &row);
    return row;
  }

  // Listening measures of a row: per sequence the mean and std over runs;
  // overall, per run the frame-weighted mean over the sequences where the
  // measure is defined, then mean and std over runs.
  void SummariseListening(const std::vector<const SystemMetrics*>& runs, EvalRow* row) const {
    row->listening_by_sequence.assign(sequences_.size(), {});
    for (const std::string& name : ListeningMetricNames()) {
      std::vector<double> overall;
      std::vector<std::vector<double>> by_sequence(sequences_.size());
      for (const SystemMetrics* run : runs) {
        auto found = run->listening.find(name);
        if (found == run->listening.end()) continue;
        double sum = 0, weight = 0;
        for (size_t i = 0; i < found->second.size() && i < sequences_.size(); ++i) {
          const double value = found->second[i];
          if (!std::isfinite(value)) continue;
          by_sequence[i].push_back(value);
          sum += value * sequences_[i].frames;
          weight += sequences_[i].frames;
        }
        if (weight > 0) overall.push_back(sum / weight);
      }
      auto value_of = [](const std::vector<double>& values) {
        if (values.empty()) return Missing("not defined");
        auto [mean, std] = MeanStd(values);
        return Value(mean, std);
      };
      row->listening[name] = value_of(overall);
      for (size_t i = 0; i < sequences_.size(); ++i) row->listening_by_sequence[i][name] = value_of(by_sequence[i]);
    }
  }

  void Compare() {
    const EvalRow* generation = report_.Row(kGenerationRow);
    const EvalRow* reconstruction = report_.Row(kReconstructionRow);
    const EvalRow* truth = report_.Row(kGroundTruthRow);
    for (const EvalRow* system : {reconstruction, generation}) {
      for (const std::string& metric : EvalMetricNames()) {
        if (metric == "nbc") continue;  // BC carries the same comparison.
        const MetricValue& value = system->metrics.at(metric);
        if (!value.available) continue;
        std::vector<std::string> beats, loses;
        for (const char* baseline : {kMeanPoseRow, kReplayRow}) {
          const MetricValue& other = report_.Row(baseline)->metrics.at(metric);
          if (!other.available) continue;
          bool better;
          // Diversity is better closer to the truth's (more than the truth
          // is not more natural), and so is a reconstruction's BC (it should
          // reproduce the truth's beats); a generation's BC is better higher,
          // the paper's direction.
          const bool toward_truth = metric == "l1div" || (metric == "bc" && system == reconstruction);
          if (toward_truth && truth->metrics.at(metric).available) {
            const double target = truth->metrics.at(metric).mean;
            better = std::abs(value.mean - target) < std::abs(other.mean - target);
          } else {
            better = HigherIsBetter(metric) ? value.mean > other.mean : value.mean < other.mean;
          }
          (better ? beats : loses).push_back(ShortName(baseline));
        }
        std::string line = absl::StrCat(system->name, " ", metric, ": ");
        if (!beats.empty()) absl::StrAppend(&line, "beats ", absl::StrJoin(beats, " and "));
        if (!loses.empty()) absl::StrAppend(&line, beats.empty() ? "" : "; ", "does NOT beat ", absl::StrJoin(loses, " and "));
        report_.comparisons.push_back(line);
      }
    }
  }

  // What psi makes of the held-out speech: its accuracy on the tokens'
  // classes (sem categories or motion-activity classes), with and without
  // the transcript, and how often each SMoC region is among the top two.
  void PsiDiagnostic() {
    torch::NoGradGuard no_grad;
    const TrainingSet& set = *eval_set_;
    if (set.windows().empty() || net_->config().speech.kind == "whisper_base") return;
    const int window = set.window_frames();
    const int classes = net_->config().rvq.num_semantic_classes;
    auto& rvq = net_->rvq();
    int64_t correct[2] = {0, 0}, total = 0;
    std::vector<int64_t> reached(net_->config().rvq.num_semantic_regions, 0);
    for (size_t w = 0; w < set.windows().size(); ++w) {
      const WindowRef& ref = set.windows()[w];
      const TrainingClip& clip = set.clips()[ref.clip];
      auto audio = FromFloats(clip.audio_features.data() + static_cast<size_t>(ref.start) * audio::kFrameFeatureDims,
                              {1, window, audio::kFrameFeatureDims}).to(device_);
      auto words = torch::zeros({1, window}, torch::kLong);
      for (int t = 0; t < window; ++t) words[0][t] = clip.word_ids[ref.start + t];
      auto speech = rvq->EncodeSpeech(audio, {});
      const TokenLabels labels = set.Labels(static_cast<int>(w), classes);
      for (int with_text = 0; with_text < 2; ++with_text) {
        auto text = with_text && clip.has_text ? rvq->EncodeText(words.to(device_), 1, speech.size(1))
                                               : rvq->EncodeText({}, 1, speech.size(1));
        auto logits = rvq->SemanticLogits(speech, text).squeeze(0).to(torch::kCPU);
        auto predicted = logits.argmax(-1);
        for (int64_t k = 0; k < logits.size(0); ++k) {
          if (!labels.semantic_valid[k]) continue;
          if (labels.semantic_targets[k * classes + predicted[k].item<int64_t>()] > 0) ++correct[with_text];
          if (with_text == 0) {
            ++total;
            auto top = std::get<1>(logits[k].topk(net_->config().rvq.active_regions));
            for (int64_t i = 0; i < top.numel(); ++i) ++reached[top[i].item<int64_t>()];
          }
        }
      }
    }
    if (total == 0) return;
    std::vector<std::string> shares;
    for (int64_t count : reached) shares.push_back(absl::StrFormat("%.2f", static_cast<double>(count) / total));
    report_.notes.push_back(absl::StrCat(
        "psi on the held-out speech: class accuracy ", absl::StrFormat("%.3f", static_cast<double>(correct[0]) / total),
        " without the transcript, ", absl::StrFormat("%.3f", static_cast<double>(correct[1]) / total),
        " with it (chance ", absl::StrFormat("%.2f", 1.0 / classes), ", ", total,
        " tokens); share of tokens routed to each SMoC region (top ", net_->config().rvq.active_regions, "): ",
        absl::StrJoin(shares, ", ")));
  }

  // ------------------------------------------------------------------ probe

  // Time-pooled content and style latents per window: kind -> part -> (N, D).
  // `known` gets each window's captured parts.
  std::map<std::string, std::map<std::string, torch::Tensor>> ProbeFeatures(
      const TrainingSet& set, std::vector<int64_t>* labels,
      std::vector<std::array<bool, motion::kNumBodyParts>>* known) {
    torch::NoGradGuard no_grad;
    const int window = set.window_frames();
    std::map<std::string, std::map<std::string, std::vector<torch::Tensor>>> pieces;
    const auto& windows = set.windows();
    for (size_t first = 0; first < windows.size(); first += 32) {
      const size_t count = std::min<size_t>(32, windows.size() - first);
      auto motion = torch::empty({static_cast<int64_t>(count), window, kFeatureDims});
      auto audio = torch::empty({static_cast<int64_t>(count), window, audio::kFrameFeatureDims});
      std::vector<torch::Tensor> mels;
      for (size_t i = 0; i < count; ++i) {
        const WindowRef& ref = windows[first + i];
        const TrainingClip& clip = set.clips()[ref.clip];
        motion[i].copy_(FromFloats(clip.features.data() + static_cast<size_t>(ref.start) * kFeatureDims, {window, kFeatureDims}));
        audio[i].copy_(FromFloats(clip.audio_features.data() + static_cast<size_t>(ref.start) * audio::kFrameFeatureDims,
                                  {window, audio::kFrameFeatureDims}));
        if (net_->config().speech.kind == "whisper_base") {
          mels.push_back(torch::tensor(set.WindowMel(static_cast<int>(first + i))).view({-1, audio::kNumMels}));
        }
        labels->push_back(clip.speaker_index);
        known->push_back(clip.part_known);
      }
      torch::Tensor mel = mels.empty() ? torch::Tensor() : torch::stack(mels).to(device_);
      model::nn::RvqForward out = net_->rvq()->forward(net_->SplitParts(motion.to(device_)), audio.to(device_), mel,
                                                       torch::Tensor(), torch::Tensor());
      for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
        pieces["content"][kPartNames[part]].push_back(out.content[part].mean(1).to(torch::kCPU));
        pieces["style"][kPartNames[part]].push_back(out.style[part].mean(1).to(torch::kCPU));
      }
    }
    std::map<std::string, std::map<std::string, torch::Tensor>> features;
    for (auto& [kind, parts] : pieces) {
      std::vector<torch::Tensor> all;
      for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
        features[kind][kPartNames[part]] = torch::cat(parts[kPartNames[part]]);
        all.push_back(features[kind][kPartNames[part]]);
      }
      features[kind]["all"] = torch::cat(all, 1);
    }
    return features;
  }

  // Softmax regression on standardised features.
  struct LinearClassifier {
    torch::Tensor mean, std, weight, bias;
    torch::Tensor Predict(const torch::Tensor& x) const {
      torch::NoGradGuard no_grad;
      return (torch::matmul((x - mean) / std, weight) + bias).argmax(1);
    }
  };
  static LinearClassifier TrainClassifier(const torch::Tensor& train_x, const torch::Tensor& train_y,
                                          int64_t classes) {
    LinearClassifier c;
    c.mean = train_x.mean(0, true);
    c.std = train_x.std(0, true, true).clamp_min(1e-6);
    auto x = (train_x - c.mean) / c.std;
    c.weight = torch::zeros({x.size(1), classes}, torch::requires_grad());
    c.bias = torch::zeros({classes}, torch::requires_grad());
    torch::optim::Adam optimizer({c.weight, c.bias},
                                 torch::optim::AdamOptions(kProbeLearningRate).weight_decay(1e-4));
    for (int step = 0; step < kProbeSteps; ++step) {
      optimizer.zero_grad();
      auto loss = torch::nn::functional::cross_entropy(torch::matmul(x, c.weight) + c.bias, train_y);
      loss.backward();
      optimizer.step();
    }
    return c;
  }
  // Accuracy on the test set of a classifier trained on the training set.
  static double ProbeAccuracy(const torch::Tensor& train_x, const torch::Tensor& train_y, const torch::Tensor& test_x,
                              const torch::Tensor& test_y, int64_t classes) {
    return TrainClassifier(train_x, train_y, classes).Predict(test_x).eq(test_y).to(torch::kFloat64).mean()
        .item<double>();
  }

  absl::Status RunProbe() {
    ProbeResult& probe = report_.probe;
    std::set<int> train_speakers;
    for (const TrainingClip& clip : train_set_->clips()) train_speakers.insert(clip.speaker_index);
    probe.num_speakers = static_cast<int>(train_speakers.size());
    if (train_speakers.size() < 2) {
      probe.reason = absl::StrCat("the training data has ", train_speakers.size(),
                                  " speaker: a speaker classifier needs at least two");
      return absl::OkStatus();
    }
    std::vector<int64_t> train_labels, test_labels;
    std::vector<std::array<bool, motion::kNumBodyParts>> train_known, test_known;
    auto train_features = ProbeFeatures(*train_set_, &train_labels, &train_known);
    if (eval_set_->windows().empty()) {
      probe.reason = "no held-out window";
      return absl::OkStatus();
    }
    auto test_features = ProbeFeatures(*eval_set_, &test_labels, &test_known);
    // Only held-out windows of speakers the probe was trained on count.
    std::vector<int64_t> keep;
    for (size_t i = 0; i < test_labels.size(); ++i) {
      if (train_speakers.count(static_cast<int>(test_labels[i]))) keep.push_back(static_cast<int64_t>(i));
    }
    if (keep.empty()) {
      probe.reason = "no held-out window of a training speaker";
      return absl::OkStatus();
    }
    // Labels as dense class indices.
    std::map<int64_t, int64_t> dense;
    for (int s : train_speakers) dense.emplace(s, static_cast<int64_t>(dense.size()));
    std::vector<int64_t> train_y, test_y;
    for (int64_t label : train_labels) train_y.push_back(dense.at(label));
    for (int64_t i : keep) test_y.push_back(dense.at(test_labels[i]));
    // A part's latents only of windows that captured it (a part at rest
    // would give its source away); "all" of windows that captured every
    // styled part.
    auto captured = [](const std::array<bool, motion::kNumBodyParts>& known, const std::string& part) {
      for (int p = 0; p < model::nn::kNumStyledParts; ++p) {
        if ((part == "all" || part == kPartNames[p]) && !known[p]) return false;
      }
      return true;
    };
    for (auto& [kind, parts] : train_features) {
      for (auto& [part, x] : parts) {
        std::vector<int64_t> train_rows, test_rows, train_part_y, test_part_y;
        std::set<int64_t> classes;
        for (size_t i = 0; i < train_y.size(); ++i) {
          if (!captured(train_known[i], part)) continue;
          train_rows.push_back(static_cast<int64_t>(i));
          train_part_y.push_back(train_y[i]);
          classes.insert(train_y[i]);
        }
        for (size_t k = 0; k < keep.size(); ++k) {
          if (!captured(test_known[keep[k]], part)) continue;
          test_rows.push_back(keep[k]);
          test_part_y.push_back(test_y[k]);
        }
        if (classes.size() < 2 || test_rows.empty()) {
          probe.accuracy[kind][part] = kUndefined;
          continue;
        }
        probe.accuracy[kind][part] = ProbeAccuracy(
            x.index_select(0, torch::tensor(train_rows, torch::kLong)), torch::tensor(train_part_y, torch::kLong),
            test_features[kind][part].index_select(0, torch::tensor(test_rows, torch::kLong)),
            torch::tensor(test_part_y, torch::kLong), static_cast<int64_t>(dense.size()));
      }
    }
    probe.applicable = true;
    probe.chance = 1.0 / static_cast<double>(dense.size());
    return absl::OkStatus();
  }

  // ------------------------------------------------------------ style probe

  // Normalised feature dims of the styled parts every training clip
  // captured: a part one speaker's source lacks would identify it.
  std::vector<int64_t> SharedStyledDims() const {
    std::vector<int64_t> dims;
    for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
      bool everywhere = true;
      for (const TrainingClip& clip : train_set_->clips()) everywhere = everywhere && clip.part_known[part];
      if (!everywhere) continue;
      const auto body_part = static_cast<motion::BodyPart>(part);
      for (int d = 0; d < motion::PartDims(body_part); ++d) dims.push_back(motion::PartOffset(body_part) + d);
    }
    return dims;
  }

  // Per kStyleWindowFrames window (every kStyleWindowStride frames) of
  // normalised features (frames x 421): the mean and std over time of `dims`.
  static void AppendPooledWindows(const float* normalised, int frames, const std::vector<int64_t>& dims,
                                  std::vector<float>* rows) {
    for (int start = 0; start + kStyleWindowFrames <= frames; start += kStyleWindowStride) {
      for (int64_t d : dims) {
        double sum = 0, sum_sq = 0;
        for (int t = start; t < start + kStyleWindowFrames; ++t) {
          const double v = normalised[static_cast<size_t>(t) * kFeatureDims + d];
          sum += v;
          sum_sq += v * v;
        }
        const double mean = sum / kStyleWindowFrames;
        rows->push_back(static_cast<float>(mean));
        rows->push_back(static_cast<float>(std::sqrt(std::max(0.0, sum_sq / kStyleWindowFrames - mean * mean))));
      }
    }
  }

  // model::ResembledSpeakers of a reference, as the served model judges it,
  // as text: the speakers at 0.01 or more, largest first.
  std::string Resembles(const motion::MotionClip& clip, const model::StyledParts& parts) {
    torch::NoGradGuard no_grad;
    const model::ModelConfig& config = net_->config();
    std::vector<bool> drives(parts.begin(), parts.begin() + model::nn::kNumStyledParts), known;
    for (const model::SpeakerEntry& speaker : config.speakers) known.push_back(speaker.has_default_style);
    if (std::find(known.begin(), known.end(), true) == known.end() ||
        std::find(drives.begin(), drives.end(), true) == drives.end()) {
      return "n/a";
    }
    motion::FeatureSequence features = motion::ClipToFeatures(clip);
    auto normalized = net_->Normalize(FromFloats(features.values.data(), {1, features.num_frames, kFeatureDims})
                                          .to(device_));
    auto weights = model::ResembledSpeakers(net_, normalized, drives, known);
    std::vector<int> order;
    for (int s = 0; s < config.num_speakers(); ++s) {
      if (weights[s].item<double>() >= 0.01) order.push_back(s);
    }
    std::sort(order.begin(), order.end(),
              [&](int a, int b) { return weights[a].item<double>() > weights[b].item<double>(); });
    std::vector<std::string> entries;
    for (int s : order) {
      entries.push_back(absl::StrFormat("%s %.2f", config.speakers[s].name, weights[s].item<double>()));
    }
    return absl::StrJoin(entries, ", ");
  }

  std::vector<float> NormalisedFeatures(const motion::MotionClip& clip) const {
    motion::FeatureSequence features = motion::ClipToFeatures(clip);
    normalizer_->Normalize(&features);
    return std::move(features.values);
  }

  // Wrist speed, height over the pelvis and spread of clips (frame-weighted).
  StyleProbeResult::MotionStats StatsOf(const std::vector<const motion::MotionClip*>& clips) const {
    constexpr int kPelvis = 0, kWrists[2] = {20, 21};
    double speed = 0, height = 0, frames = 0, moves = 0;
    double sum[3] = {0, 0, 0}, sum_sq[3] = {0, 0, 0};
    for (const motion::MotionClip* clip : clips) {
      const std::vector<float> p = MetricJointPositions(*clip, options_.bc.zero_global_orient);
      auto at = [&](int t, int joint, int axis) { return p[(static_cast<size_t>(t) * motion::kNumJoints + joint) * 3 + axis]; };
      for (int t = 0; t < clip->num_frames; ++t) {
        for (int wrist : kWrists) {
          height += at(t, wrist, 1) - at(t, kPelvis, 1);
          for (int k = 0; k < 3; ++k) {
            const double v = at(t, wrist, k) - at(t, kPelvis, k);
            sum[k] += v;
            sum_sq[k] += v * v;
          }
          if (t > 0) {
            double step = 0;
            for (int k = 0; k < 3; ++k) step += std::pow(at(t, wrist, k) - at(t - 1, wrist, k), 2);
            speed += std::sqrt(step) * motion::kFrameRateHz;
            ++moves;
          }
          ++frames;
        }
      }
    }
    StyleProbeResult::MotionStats stats;
    if (frames == 0) return stats;
    stats.wrist_speed = moves > 0 ? speed / moves : 0;
    stats.hand_height = height / frames;
    double variance = 0;
    for (int k = 0; k < 3; ++k) variance += sum_sq[k] / frames - std::pow(sum[k] / frames, 2);
    stats.amplitude = std::sqrt(std::max(0.0, variance / 3));
    return stats;
  }

  absl::Status RunStyleProbe() {
    StyleProbeResult& result = report_.style_probe;
    result.window_frames = kStyleWindowFrames;
    std::map<int, int64_t> dense;  // Model speaker index -> class.
    for (const TrainingClip& clip : train_set_->clips()) dense.emplace(clip.speaker_index, 0);
    if (dense.size() < 2) {
      result.reason = absl::StrCat("the training data has ", dense.size(), " speaker: whose style needs two or more");
      return absl::OkStatus();
    }
    int64_t next = 0;
    for (auto& [speaker, label] : dense) label = next++;
    const std::vector<int64_t> dims = SharedStyledDims();
    if (dims.empty()) {
      result.reason = "no styled part is captured by every training clip";
      return absl::OkStatus();
    }
    // The classifier: real training motion of every training speaker.
    std::vector<float> rows;
    std::vector<int64_t> labels;
    for (const TrainingClip& clip : train_set_->clips()) {
      const size_t before = rows.size();
      AppendPooledWindows(clip.features.data(), clip.num_frames, dims, &rows);
      labels.insert(labels.end(), (rows.size() - before) / (2 * dims.size()), dense.at(clip.speaker_index));
    }
    const int64_t width = static_cast<int64_t>(2 * dims.size());
    const auto classes = static_cast<int64_t>(dense.size());
    const LinearClassifier classifier =
        TrainClassifier(torch::tensor(rows).view({-1, width}), torch::tensor(labels, torch::kLong), classes);
    result.chance = 1.0 / static_cast<double>(classes);
    // Sanity: the classifier on real held-out motion.
    std::vector<float> held_rows;
    std::vector<int64_t> held_labels;
    for (const TrainingClip& clip : eval_set_->clips()) {
      if (!dense.count(clip.speaker_index)) continue;
      const size_t before = held_rows.size();
      AppendPooledWindows(clip.features.data(), clip.num_frames, dims, &held_rows);
      held_labels.insert(held_labels.end(), (held_rows.size() - before) / width, dense.at(clip.speaker_index));
    }
    if (!held_rows.empty()) {
      result.real_accuracy = classifier.Predict(torch::tensor(held_rows).view({-1, width}))
                                 .eq(torch::tensor(held_labels, torch::kLong))
                                 .to(torch::kFloat64)
                                 .mean()
                                 .item<double>();
    }
    // One audio for every reference: the longest held-out sequence spoken
    // by the model's default speaker (else the longest).
    const std::string& default_id = net_->config().default_speaker_id;
    auto spoken_by_default = [&](const Sequence& s) {
      return absl::StrCat(eval_data_->clips()[s.clip].speaker_id) == default_id;
    };
    const Sequence* audio = nullptr;
    for (const Sequence& s : sequences_) {
      const bool better = audio == nullptr || spoken_by_default(s) > spoken_by_default(*audio) ||
                          (spoken_by_default(s) == spoken_by_default(*audio) && s.frames > audio->frames);
      if (better) audio = &s;
    }
    if (audio == nullptr) {
      result.reason = "no held-out sequence";
      return absl::OkStatus();
    }
    result.audio_clip = eval_data_->clips()[audio->clip].id;
    PERSONA_ASSIGN_OR_RETURN(std::vector<motion::MotionClip> unreferenced,
                             GenerateRuns(*audio, quality_profile_, audio->audio, {}, {}, kStyleProbeRuns));
    std::vector<const motion::MotionClip*> unreferenced_clips;
    for (const motion::MotionClip& clip : unreferenced) unreferenced_clips.push_back(&clip);
    const StyleProbeResult::MotionStats unreferenced_stats = StatsOf(unreferenced_clips);
    // Per pooled window of the generated runs: whether it is labelled `label`.
    auto labelled_as = [&](const std::vector<motion::MotionClip>& generated, int64_t label) {
      std::vector<float> rows;
      for (const motion::MotionClip& run : generated) {
        const std::vector<float> features = NormalisedFeatures(run);
        AppendPooledWindows(features.data(), run.num_frames, dims, &rows);
      }
      if (rows.empty()) return torch::zeros({0}, torch::kBool);
      return classifier.Predict(torch::tensor(rows).view({-1, width})).eq(label);
    };
    double accuracy_sum = 0, id_accuracy_sum = 0;
    for (const auto& [speaker, label] : dense) {
      // The reference: the speaker's longest held-out clip.
      const data::Beat2Clip* reference = nullptr;
      for (const data::Beat2Clip& clip : eval_data_->clips()) {
        if (data_config_.SpeakerIndex(absl::StrCat(clip.speaker_id)) != speaker) continue;
        if (reference == nullptr || clip.num_frames > reference->num_frames) reference = &clip;
      }
      if (reference == nullptr || reference->num_frames < 4) continue;
      model::StyleReference style{reference->motion, {}};
      std::vector<std::string> part_names;
      for (int part = 0; part < model::nn::kNumStyledParts; ++part) {
        style.parts[part] = reference->part_known[part];
        if (style.parts[part]) part_names.push_back(kPartNames[part]);
      }
      StyleProbeResult::Speaker entry;
      entry.name = data_config_.speakers[speaker].name;
      entry.reference_clip = reference->id;
      entry.parts = absl::StrJoin(part_names, ", ");
      entry.resembles = Resembles(reference->motion, style.parts);
      PERSONA_ASSIGN_OR_RETURN(std::vector<motion::MotionClip> runs,
                               GenerateRuns(*audio, quality_profile_, audio->audio, {}, {style}, kStyleProbeRuns));
      std::vector<const motion::MotionClip*> generated_clips;
      for (const motion::MotionClip& run : runs) generated_clips.push_back(&run);
      const torch::Tensor hits = labelled_as(runs, label);
      entry.windows = static_cast<int>(hits.size(0));
      if (entry.windows == 0) continue;
      entry.accuracy = hits.to(torch::kFloat64).mean().item<double>();
      Sequence as_speaker = *audio;
      as_speaker.model_speaker = speaker;
      PERSONA_ASSIGN_OR_RETURN(std::vector<motion::MotionClip> id_runs,
                               GenerateRuns(as_speaker, quality_profile_, audio->audio, {}, {}, kStyleProbeRuns));
      const torch::Tensor id_hits = labelled_as(id_runs, label);
      if (id_hits.size(0) > 0) entry.id_accuracy = id_hits.to(torch::kFloat64).mean().item<double>();
      std::vector<const motion::MotionClip*> real_clips;
      for (const data::Beat2Clip& clip : train_data_->clips()) {
        if (data_config_.SpeakerIndex(absl::StrCat(clip.speaker_id)) == speaker) real_clips.push_back(&clip.motion);
      }
      entry.real = StatsOf(real_clips);
      entry.referenced = StatsOf(generated_clips);
      entry.unreferenced = unreferenced_stats;
      auto closer = [](double real, double with, double without) { return std::abs(with - real) < std::abs(without - real); };
      entry.stats_closer = closer(entry.real.wrist_speed, entry.referenced.wrist_speed, entry.unreferenced.wrist_speed) +
                           closer(entry.real.hand_height, entry.referenced.hand_height, entry.unreferenced.hand_height) +
                           closer(entry.real.amplitude, entry.referenced.amplitude, entry.unreferenced.amplitude);
      accuracy_sum += entry.accuracy;
      id_accuracy_sum += entry.id_accuracy;
      result.speakers.push_back(std::move(entry));
    }
    if (result.speakers.size() < 2) {
      result.reason = "fewer than two training speakers have a held-out reference clip";
      return absl::OkStatus();
    }
    result.generated_accuracy = accuracy_sum / static_cast<double>(result.speakers.size());
    result.id_accuracy = id_accuracy_sum / static_cast<double>(result.speakers.size());
    result.applicable = true;
    return absl::OkStatus();
  }

  // ---------------------------------------------------------------- output

  absl::Status WriteOutputs() {
    if (options_.update_model_card) PERSONA_RETURN_IF_ERROR(UpdateModelCard());
    if (options_.out_dir.empty()) return absl::OkStatus();
    std::error_code error;
    fs::create_directories(options_.out_dir, error);
    if (error) return absl::PermissionDeniedError(absl::StrCat(options_.out_dir, ": ", error.message()));
    const fs::path out(options_.out_dir);
    PERSONA_RETURN_IF_ERROR(WriteStringToFile((out / "eval.md").string(), report_.Markdown()));
    PERSONA_RETURN_IF_ERROR(WriteStringToFile((out / "eval.csv").string(), report_.Csv()));
    PERSONA_RETURN_IF_ERROR(WriteStringToFile((out / "eval.json").string(), report_.Json()));
    std::vector<std::string> series;
    std::vector<std::vector<double>> values, errors;
    const std::vector<std::string> categories = {"upper", "hands", "lower", "face", "weighted"};
    const char* const metrics[5] = {"jrmse_upper", "jrmse_hands", "jrmse_lower", "jrmse_face", "jrmse"};
    for (const Sequence& sequence : sequences_) {
      // Every 0.5 s of the first 8 s: the motion beside the real capture.
      std::vector<int> frames;
      for (int t = 0; t < sequence.frames && frames.size() < 16; t += motion::kFrameRateHz / 2) frames.push_back(t);
      std::vector<SkeletonRow> rows;
      for (const auto& [label, positions] : sequence.sheet_rows) rows.push_back({label, positions});
      const std::string& id = eval_data_->clips()[sequence.clip].id;
      PERSONA_RETURN_IF_ERROR(PlotSkeletonSheet((out / absl::StrCat("skeletons_", id, ".png")).string(),
                                                absl::StrCat(id, ", held out: front view every 0.5 s"), rows, frames));
    }
    for (const EvalRow& row : report_.rows) {
      if (row.name == kGroundTruthRow) continue;
      series.push_back(row.name);
      values.emplace_back();
      errors.emplace_back();
      for (const char* metric : metrics) {
        values.back().push_back(row.metrics.at(metric).mean);
        errors.back().push_back(row.metrics.at(metric).std);
      }
    }
    PERSONA_RETURN_IF_ERROR(PlotGroupedBars((out / "part_errors.png").string(),
                                            "Held-out JRMSE per body part (mean +- std over 128-frame chunks)",
                                            "JRMSE (rot6d, squared)", categories, series, values, errors,
                                            /*log_scale=*/true));
    if (!options_.train_log.empty()) {
      PERSONA_RETURN_IF_ERROR(PlotTrainingCurves(options_.train_log, (out / "training_curves.png").string()));
    }
    return absl::OkStatus();
  }

  absl::Status UpdateModelCard() {
    const std::string path = (fs::path(options_.model_dir) / model::kModelCardFileName).string();
    std::string card;
    if (auto existing = ReadFileToString(path); existing.ok()) card = *existing;
    const size_t section = card.find(kCardSection);
    if (section != std::string::npos) card.resize(section);
    while (!card.empty() && card.back() == '\n') card.pop_back();
    absl::StrAppend(&card, card.empty() ? "" : "\n\n", kCardSection, "\n\n", "Measured by persona-eval on ",
                    report_.sequences, " held-out sequence(s), ", report_.frames, " frames (",
                    absl::StrFormat("%.1f", report_.frames / 30.0), " s).\n\n", report_.Markdown());
    return WriteStringToFile(path, card);
  }

  EvalOptions options_;
  torch::Device device_{torch::kCPU};
  PersonaNet net_{nullptr};
  PersonaNet fgd_net_{nullptr};  // FGD's encoder: net_ unless fgd_model_dir names another.
  std::unique_ptr<engine::Engine> engine_;
  engine::StreamProfile quality_profile_, low_latency_profile_, live_profile_;
  std::optional<MouthReadout> mouth_readout_;
  model::DecodingOptions decoding_;  // The model's, with the overrides applied.
  std::optional<motion::Normalizer> normalizer_;
  model::ModelConfig data_config_;
  std::optional<data::Beat2Dataset> train_data_, eval_data_;
  std::optional<TrainingSet> train_set_, eval_set_;
  std::vector<Sequence> sequences_;
  std::vector<float> mean_velocity_;
  std::string mean_velocity_source_;
  EvalReport report_;
};

std::string Format(const MetricValue& value, bool with_std) {
  if (!value.available) return "n/a";
  if (with_std && value.std > 0) return absl::StrFormat("%.4g ± %.2g", value.mean, value.std);
  return absl::StrFormat("%.4g", value.mean);
}

}  // namespace

const std::vector<std::string>& EvalMetricNames() {
  static const std::vector<std::string>* const names = new std::vector<std::string>{
      "jrmse_upper", "jrmse_hands", "jrmse_lower", "jrmse_face", "jrmse", "fgd", "bc", "nbc", "l1div"};
  return *names;
}

const std::vector<std::string>& PartFgdNames() {
  static const std::vector<std::string>* const names =
      new std::vector<std::string>{"fgd_upper", "fgd_hands", "fgd_lower", "fgd_face"};
  return *names;
}

const std::vector<std::string>& ListeningMetricNames() {
  static const std::vector<std::string>* const names = new std::vector<std::string>{
      "jaw_rms_r",        "mouth_r",          "beat_gain",           "jitter_upper",          "jitter_hands",
      "jitter_lower",     "wrist_3_8hz",      "join_quality",        "join_low_latency",      "join_live", "silence_speed_ratio",
      "silence10_speed_ratio", "silence10_jaw_ratio"};
  return *names;
}

bool HigherIsBetter(const std::string& metric) { return metric == "bc" || metric == "l1div"; }

const EvalRow* EvalReport::Row(const std::string& name) const {
  for (const EvalRow& row : rows) {
    if (row.name == name) return &row;
  }
  return nullptr;
}

std::string EvalReport::Markdown() const {
  std::string md = absl::StrCat("| system | ", absl::StrJoin(EvalMetricNames(), " | "), " |\n|---|");
  for (size_t i = 0; i < EvalMetricNames().size(); ++i) absl::StrAppend(&md, "---|");
  absl::StrAppend(&md, "\n");
  for (const EvalRow& row : rows) {
    absl::StrAppend(&md, "| ", row.name, " |");
    for (const std::string& metric : EvalMetricNames()) {
      absl::StrAppend(&md, " ", Format(row.metrics.at(metric), true), " |");
    }
    absl::StrAppend(&md, "\n");
  }
  absl::StrAppend(&md, "\nFGD per part (each part's encoder latents alone):\n\n| system | ",
                  absl::StrJoin(PartFgdNames(), " | "), " |\n|---|---|---|---|---|\n");
  for (const EvalRow& row : rows) {
    if (row.name == kGroundTruthRow) continue;
    absl::StrAppend(&md, "| ", row.name, " |");
    for (const std::string& metric : PartFgdNames()) {
      absl::StrAppend(&md, " ", Format(row.metrics.at(metric), true), " |");
    }
    absl::StrAppend(&md, "\n");
  }
  absl::StrAppend(&md,
                  "\nJRMSE: mean squared error of the un-normalised rot6d / translation / expression features per "
                  "part, weighted by Appendix D's dims (face 100, upper 78, hands 180, lower 57); ± is the std over "
                  "128-frame chunks. FGD: Frechet distance of the RVQ-VAE encoder's concatenated part latents to "
                  "the ground truth's. BC: beat consistency (threshold 0.3, sigma 0.3 s, 2 s trims, global "
                  "orientation kept); NBC = BC / BC of the ground truth. L1div: L1 diversity of the joint positions. "
                  "Generation: ± is the std over runs. The diagnostic row (not a baseline) replays the training clip "
                  "from ", kReplayOffsets, " evenly spaced start frames, the first being the baseline's: ± is the "
                  "std over those starts.\n\n");
  if (!comparisons.empty()) {
    absl::StrAppend(&md,
                    "Against the baselines (JRMSE and FGD lower, L1div closer to the truth's, BC higher for the "
                    "generation and closer to the truth's for the reconstruction):\n\n");
    for (const std::string& line : comparisons) absl::StrAppend(&md, "- ", line, "\n");
    absl::StrAppend(&md,
                    "\nA generation's JRMSE against the truth is listed for completeness only: the mean pose "
                    "minimises squared error by construction, and motion with the truth's variance but its own "
                    "timing scores about twice the truth's variance.\n\n");
  }
  auto listening_table = [&](const std::string& title, int sequence) {
    absl::StrAppend(&md, title, "\n\n| system | ", absl::StrJoin(ListeningMetricNames(), " | "), " |\n|---|");
    for (size_t i = 0; i < ListeningMetricNames().size(); ++i) absl::StrAppend(&md, "---|");
    absl::StrAppend(&md, "\n");
    for (const EvalRow& row : rows) {
      if (row.name == kReplayOffsetsRow) continue;
      absl::StrAppend(&md, "| ", row.name, " |");
      for (const std::string& metric : ListeningMetricNames()) {
        const auto& values = sequence < 0 ? row.listening : row.listening_by_sequence.at(sequence);
        auto found = values.find(metric);
        absl::StrAppend(&md, " ", found == values.end() ? "n/a" : Format(found->second, true), " |");
      }
      absl::StrAppend(&md, "\n");
    }
    absl::StrAppend(&md, "\n");
  };
  listening_table("Listening measures, all held-out sequences (frame-weighted mean over sequences):", -1);
  for (size_t i = 0; i < sequence_names.size(); ++i) {
    listening_table(absl::StrCat("Listening measures, ", sequence_names[i], ":"), static_cast<int>(i));
  }
  absl::StrAppend(&md,
                  "jaw_rms_r: Pearson r of the jaw opening with the audio RMS per frame; mouth_r: r of a linear "
                  "read-out of the RMS from the expressions and jaw (least squares on the real training frames) "
                  "with the RMS; beat_gain: BC minus the mean BC over circular onset shifts of 1 s or more; "
                  "jitter_*: mean |acceleration| / mean speed of the part's joints (1/s); wrist_3_8hz: share of "
                  "the wrists' velocity power in 3-8 Hz; join_quality / join_low_latency / join_live: upper-body "
                  "|acceleration| on the frames where the profile's windows hand over (quality: the 8 frames after "
                  "each locked prefix; low_latency: each crossfade; live: the frame before each hop's first and "
                  "that one) over that elsewhere; silence_speed_ratio: upper-body speed "
                  "in silences of at least 1 s (from 0.5 s in) over that in speech; silence10_*: the sequence's "
                  "audio with 10 s of digital silence inserted at its middle, upper-body (jaw) speed in seconds "
                  "2-10 of it over that in speech. Generation: ± is the std over runs.\n\n");
  absl::StrAppend(&md, "Disentanglement probe (speaker accuracy of a linear classifier): ");
  if (!probe.applicable) {
    absl::StrAppend(&md, "not applicable: ", probe.reason, ".\n");
  } else {
    absl::StrAppend(&md, probe.num_speakers, " speakers, chance ", absl::StrFormat("%.3f", probe.chance),
                    "\n\n| latents | upper | hands | lower | all |\n|---|---|---|---|---|\n");
    for (const auto& [kind, parts] : probe.accuracy) {
      absl::StrAppend(&md, "| ", kind, " |");
      for (const char* part : {"upper", "hands", "lower", "all"}) {
        const double accuracy = parts.at(part);
        absl::StrAppend(&md, " ", std::isnan(accuracy) ? "n/a" : absl::StrFormat("%.3f", accuracy), " |");
      }
      absl::StrAppend(&md, "\n");
    }
  }
  absl::StrAppend(&md, "\nGenerated-style probe (whose style a generation took): ");
  if (!style_probe.applicable) {
    absl::StrAppend(&md, "not applicable: ", style_probe.reason, ".\n");
  } else {
    absl::StrAppend(
        &md, "a linear speaker classifier on ", style_probe.window_frames,
        "-frame windows of real training motion (mean and std of the styled parts every source captured) labels "
        "motion generated for the audio of `", style_probe.audio_clip,
        "` as the model's default speaker, conditioned on each speaker's held-out clip. Accuracy ",
        absl::StrFormat("%.3f", style_probe.generated_accuracy), " (chance ",
        absl::StrFormat("%.3f", style_probe.chance), "; the classifier on real held-out motion: ",
        absl::StrFormat("%.3f", style_probe.real_accuracy),
        "). Generated as each speaker instead (its speaker_id, no reference): ",
        absl::StrFormat("%.3f", style_probe.id_accuracy),
        ". `resembles`: the known speakers the model judged the reference to resemble (its driven parts' content "
        "follows them; docs/model.md). Statistics: wrist speed (m/s), wrist height over the pelvis (m), wrist "
        "spread (m), real / with the reference / without; `closer`: how many of the three the reference moved "
        "toward the real ones.\n\n"
        "| reference | parts | resembles | windows | labelled as it | as its speaker_id | speed | height | spread | "
        "closer |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for (const StyleProbeResult::Speaker& s : style_probe.speakers) {
      auto triple = [](double real, double with, double without) {
        return absl::StrFormat("%.3f / %.3f / %.3f", real, with, without);
      };
      absl::StrAppend(&md, "| ", s.name, " (`", s.reference_clip, "`) | ", s.parts, " | ", s.resembles, " | ",
                      s.windows, " | ",
                      absl::StrFormat("%.3f", s.accuracy), " | ", absl::StrFormat("%.3f", s.id_accuracy), " | ",
                      triple(s.real.wrist_speed, s.referenced.wrist_speed, s.unreferenced.wrist_speed), " | ",
                      triple(s.real.hand_height, s.referenced.hand_height, s.unreferenced.hand_height), " | ",
                      triple(s.real.amplitude, s.referenced.amplitude, s.unreferenced.amplitude), " | ",
                      s.stats_closer, " of 3 |\n");
    }
  }
  for (const std::string& note : notes) absl::StrAppend(&md, "\n", note, "\n");
  return md;
}

std::string EvalReport::Csv() const {
  std::string csv = "system,metric,available,mean,std\n";
  std::vector<std::string> metrics = EvalMetricNames();
  metrics.insert(metrics.end(), PartFgdNames().begin(), PartFgdNames().end());
  for (const EvalRow& row : rows) {
    for (const std::string& metric : metrics) {
      const MetricValue& value = row.metrics.at(metric);
      absl::StrAppend(&csv, row.name, ",", metric, ",", value.available ? 1 : 0, ",",
                      absl::StrFormat("%.9g", value.mean), ",", absl::StrFormat("%.9g", value.std), "\n");
    }
    for (const auto& [metric, value] : row.listening) {
      absl::StrAppend(&csv, row.name, ",", metric, ",", value.available ? 1 : 0, ",",
                      absl::StrFormat("%.9g", value.mean), ",", absl::StrFormat("%.9g", value.std), "\n");
    }
  }
  return csv;
}

std::string EvalReport::Json() const {
  json out;
  out["model_dir"] = model_dir;
  out["sequences"] = sequences;
  out["frames"] = frames;
  for (const EvalRow& row : rows) {
    json metrics;
    for (const auto& [name, value] : row.metrics) {
      metrics[name] = value.available ? json{{"mean", value.mean}, {"std", value.std}}
                                      : json{{"available", false}, {"note", value.note}};
    }
    out["rows"][row.name] = metrics;
    auto listening_json = [](const std::map<std::string, MetricValue>& values) {
      json result;
      for (const auto& [name, value] : values) {
        result[name] = value.available ? json{{"mean", value.mean}, {"std", value.std}}
                                       : json{{"available", false}, {"note", value.note}};
      }
      return result;
    };
    out["listening"][row.name]["all"] = listening_json(row.listening);
    for (size_t i = 0; i < row.listening_by_sequence.size() && i < sequence_names.size(); ++i) {
      out["listening"][row.name][sequence_names[i]] = listening_json(row.listening_by_sequence[i]);
    }
  }
  out["comparisons"] = comparisons;
  out["notes"] = notes;
  json probe_json = {{"applicable", probe.applicable}, {"reason", probe.reason},
                     {"num_speakers", probe.num_speakers}, {"chance", probe.chance}};
  for (const auto& [kind, parts] : probe.accuracy) probe_json["accuracy"][kind] = parts;
  out["probe"] = probe_json;
  json style_json = {{"applicable", style_probe.applicable}, {"reason", style_probe.reason},
                     {"chance", style_probe.chance}, {"real_accuracy", style_probe.real_accuracy},
                     {"generated_accuracy", style_probe.generated_accuracy},
                     {"id_accuracy", style_probe.id_accuracy}, {"audio_clip", style_probe.audio_clip},
                     {"window_frames", style_probe.window_frames}};
  auto stats_json = [](const StyleProbeResult::MotionStats& m) {
    return json{{"wrist_speed", m.wrist_speed}, {"hand_height", m.hand_height}, {"amplitude", m.amplitude}};
  };
  for (const StyleProbeResult::Speaker& s : style_probe.speakers) {
    style_json["speakers"].push_back({{"name", s.name}, {"reference_clip", s.reference_clip}, {"parts", s.parts},
                                      {"resembles", s.resembles},
                                      {"windows", s.windows}, {"accuracy", s.accuracy},
                                      {"id_accuracy", s.id_accuracy},
                                      {"real", stats_json(s.real)}, {"referenced", stats_json(s.referenced)},
                                      {"unreferenced", stats_json(s.unreferenced)},
                                      {"stats_closer", s.stats_closer}});
  }
  out["style_probe"] = style_json;
  return out.dump(2) + "\n";
}

absl::StatusOr<double> FrechetDistance(const std::vector<float>& a, const std::vector<float>& b, int dims) {
  if (dims <= 0 || a.size() % dims != 0 || b.size() % dims != 0) {
    return absl::InvalidArgumentError("feature sets must be rows of `dims` values");
  }
  const int64_t rows_a = static_cast<int64_t>(a.size()) / dims, rows_b = static_cast<int64_t>(b.size()) / dims;
  if (rows_a < 2 || rows_b < 2) return absl::InvalidArgumentError("each feature set needs at least two rows");
  try {
    torch::NoGradGuard no_grad;
    auto x = FromFloats(a.data(), {rows_a, dims}).to(torch::kFloat64);
    auto y = FromFloats(b.data(), {rows_b, dims}).to(torch::kFloat64);
    auto mu_x = x.mean(0), mu_y = y.mean(0);
    // np.cov(rowvar=False): unbiased.
    auto cov_x = torch::matmul((x - mu_x).t(), x - mu_x) / static_cast<double>(rows_a - 1);
    auto cov_y = torch::matmul((y - mu_y).t(), y - mu_y) / static_cast<double>(rows_b - 1);
    auto [values_x, vectors_x] = torch::linalg_eigh(cov_x, "L");
    auto root_x = torch::matmul(vectors_x * values_x.clamp_min(0).sqrt().unsqueeze(0), vectors_x.t());
    auto middle = torch::matmul(torch::matmul(root_x, cov_y), root_x);
    middle = (middle + middle.t()) / 2.0;
    auto trace_root = torch::linalg_eigvalsh(middle, "L").clamp_min(0).sqrt().sum();
    const double distance = (mu_x - mu_y).pow(2).sum().item<double>() + cov_x.trace().item<double>() +
                            cov_y.trace().item<double>() - 2.0 * trace_root.item<double>();
    // Rounding can leave an identical pair a hair below zero.
    return std::max(0.0, distance);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("Frechet distance failed: ", e.what()));
  }
}

absl::StatusOr<EvalReport> RunEvaluation(const EvalOptions& options) {
  try {
    Evaluator evaluator(options);
    return evaluator.Run();
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("evaluation failed: ", e.what()));
  }
}

}  // namespace persona::train
