// The libtorch GestureModel. This file is the model boundary: libtorch
// exceptions are caught here and nowhere else, and become absl::Status.
#include "core/model/torch_gesture_model.h"

#include <ATen/Parallel.h>
#include <torch/cuda.h>
#include <torch/torch.h>

#include <chrono>
#include <map>
#include <numeric>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/audio/features.h"
#include "core/model/checkpoint.h"
#include "core/model/generation.h"
#include "core/model/torch_device.h"
#include "core/motion/body_parts.h"
#include "core/util/status_macros.h"

namespace persona::model {
namespace {

constexpr int kMelBins = 80;

// Global style tokens per styled part, which parts the references drove
// (the others take the speaker's own style at generation), and the mix of
// known speakers the driven parts' CMTs are conditioned on.
class TorchStyleCondition : public StyleCondition {
 public:
  TorchStyleCondition(torch::Tensor global_style, StyledParts driven, torch::Tensor speaker_weights)
      : StyleCondition(MeanOverDriven(speaker_weights, driven)),
        global_style_(std::move(global_style)),
        driven_(driven),
        speaker_weights_(std::move(speaker_weights)) {}
  const torch::Tensor& global_style() const { return global_style_; }  // (3, d), CPU float
  bool drives(int part) const { return driven_[part]; }
  // (3, speakers) CPU float: the driven parts' CMT speaker mix; undefined
  // when the model has no known speakers.
  const torch::Tensor& speaker_weights() const { return speaker_weights_; }

 private:
  // What the driven parts resemble on average, for the session summary.
  static std::vector<float> MeanOverDriven(const torch::Tensor& weights, const StyledParts& driven) {
    if (!weights.defined()) return {};
    std::vector<int64_t> rows;
    for (int part = 0; part < nn::kNumStyledParts; ++part) {
      if (driven[part]) rows.push_back(part);
    }
    auto mean = weights.index_select(0, torch::tensor(rows, torch::kLong)).mean(0).contiguous();
    return std::vector<float>(mean.data_ptr<float>(), mean.data_ptr<float>() + mean.numel());
  }

  torch::Tensor global_style_;
  StyledParts driven_;
  torch::Tensor speaker_weights_;
};

// Style references encoded slice by slice: each slice's tokens come from
// the motion encoder with MotionEncoderContextFrames of context either side,
// so they are the whole clip's, and the global style tokens of its chunks
// are summed; Finish takes their mean and judges which speakers each
// reference resembles.
class TorchStyleEncoding : public StyleEncoding {
 public:
  struct Reference {
    StyledParts parts{};
    motion::FeatureSequence features;  // Un-normalised.
  };

  TorchStyleEncoding(nn::PersonaNet net, torch::Device device, std::vector<Reference> references)
      : net_(std::move(net)), device_(device), references_(std::move(references)), sums_(references_.size()),
        chunks_done_(references_.size(), 0) {}

  absl::StatusOr<bool> Advance(int max_frames) override {
    try {
      torch::InferenceMode guard;
      const ModelConfig& config = net_->config();
      const int64_t step = config.downsample_factor();
      int64_t budget = max_frames;
      bool progressed = false;
      while (current_ < references_.size()) {
        const int64_t tokens = references_[current_].features.num_frames / step;
        const int64_t chunk = std::min(tokens, StyleChunkTokens(config));
        const int64_t chunks = tokens / chunk;
        int64_t affordable = budget / (chunk * step);
        if (affordable == 0) {
          if (progressed) return false;
          affordable = 1;
        }
        const int64_t take = std::min(chunks - chunks_done_[current_], affordable);
        EncodeChunks(current_, take, chunk);
        budget -= take * chunk * step;
        progressed = true;
        if (chunks_done_[current_] == chunks) ++current_;
      }
      return true;
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("style encoding failed: ", e.what()));
    }
  }

  absl::StatusOr<std::shared_ptr<const StyleCondition>> Finish() override {
    if (current_ < references_.size()) return absl::FailedPreconditionError("style encoding not finished");
    try {
      torch::InferenceMode guard;
      const ModelConfig& config = net_->config();
      std::vector<torch::Tensor> parts(nn::kNumStyledParts), part_weights(nn::kNumStyledParts);
      StyledParts driven{};
      std::vector<bool> known;
      for (const SpeakerEntry& speaker : config.speakers) known.push_back(speaker.has_default_style);
      const bool any_known = std::find(known.begin(), known.end(), true) != known.end();
      for (size_t i = 0; i < references_.size(); ++i) {
        auto global = (sums_[i] / static_cast<double>(chunks_done_[i])).to(torch::kCPU, torch::kFloat32);
        std::vector<bool> drives(nn::kNumStyledParts, false);
        for (int part = 0; part < nn::kNumStyledParts; ++part) {
          if (driven[part] || !references_[i].parts[part]) continue;
          parts[part] = global[part].clone();
          driven[part] = drives[part] = true;
        }
        if (!any_known || std::find(drives.begin(), drives.end(), true) == drives.end()) continue;
        // The parts this reference drives follow the speakers its posture
        // there resembles, judged over those parts together.
        auto weights = ResembledSpeakers(net_, Normalized(i, 0, Usable(i)), drives, known);
        for (int part = 0; part < nn::kNumStyledParts; ++part) {
          if (drives[part]) part_weights[part] = weights;
        }
      }
      // Undriven rows are placeholders; generation uses the speaker's style.
      const int first_driven = static_cast<int>(std::find(driven.begin(), driven.end(), true) - driven.begin());
      for (int part = 0; part < nn::kNumStyledParts; ++part) {
        if (!driven[part]) parts[part] = torch::zeros_like(parts[first_driven]);
      }
      torch::Tensor weights;  // (3, speakers); rows of undriven parts unused
      if (any_known) {
        for (int part = 0; part < nn::kNumStyledParts; ++part) {
          if (!part_weights[part].defined()) part_weights[part] = torch::zeros({config.num_speakers()});
        }
        weights = torch::stack(part_weights);
      }
      return std::make_shared<TorchStyleCondition>(torch::stack(parts), driven, std::move(weights));
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("style encoding failed: ", e.what()));
    }
  }

 private:
  // The frames of reference i the model reads: whole tokens.
  int64_t Usable(size_t i) const {
    const int64_t step = net_->config().downsample_factor();
    return references_[i].features.num_frames / step * step;
  }
  // Frames [from, to) of reference i, normalised, on the device (1, T, 421).
  torch::Tensor Normalized(size_t i, int64_t from, int64_t to) {
    auto& values = references_[i].features.values;
    auto slice = torch::from_blob(values.data() + from * motion::kFrameFeatureDims,
                                  {1, to - from, motion::kFrameFeatureDims}, torch::kFloat32);
    return net_->Normalize(slice.to(device_));
  }
  // The next `take` chunks of `chunk` tokens of reference i.
  void EncodeChunks(size_t i, int64_t take, int64_t chunk) {
    const int64_t step = net_->config().downsample_factor();
    const int64_t context = MotionEncoderContextFrames(net_->config());
    const int64_t begin = chunks_done_[i] * chunk * step, end = begin + take * chunk * step;
    const int64_t from = std::max<int64_t>(0, begin - context), to = std::min(Usable(i), end + context);
    auto indices = net_->rvq()->Tokenize(net_->SplitParts(Normalized(i, from, to)));
    auto sum = SumChunkGlobalStyles(net_, indices, (begin - from) / step, take, chunk);
    sums_[i] = sums_[i].defined() ? sums_[i] + sum : sum;
    chunks_done_[i] += take;
  }

  nn::PersonaNet net_;
  torch::Device device_;
  std::vector<Reference> references_;
  std::vector<torch::Tensor> sums_;    // Per reference: (3, d) sum over its chunks so far.
  std::vector<int64_t> chunks_done_;
  size_t current_ = 0;                 // The reference being encoded.
};

// FNV-1a (64 bit) over a model's config and weights as stored: tells two
// copies of the same model from different ones (not a defence against
// forgery; resume tokens are signed, server/resume_token.h). The bytes, not
// the loaded tensors: modules used only in training (the phoneme predictor)
// are not exported and start random at every load.
std::string ModelFingerprint(absl::string_view config_json, absl::string_view weights) {
  uint64_t hash = 0xcbf29ce484222325ULL;
  for (absl::string_view bytes : {config_json, absl::string_view("\0", 1), weights}) {
    for (unsigned char c : bytes) hash = (hash ^ c) * 0x100000001b3ULL;
  }
  return absl::StrFormat("%016x", hash);
}

class TorchGestureModel : public GestureModel {
 public:
  TorchGestureModel(nn::PersonaNet net, torch::Device device, std::string device_name, std::string precision,
                    const std::string& weights_fingerprint)
      : net_(std::move(net)), device_(device), device_name_(std::move(device_name)),
        precision_(std::move(precision)), fingerprint_(absl::StrCat(weights_fingerprint, "-", precision_)) {}

  absl::Status Prepare() {
    try {
      auto betas = net_->speaker_betas.to(torch::kCPU, torch::kFloat32).contiguous();
      for (int64_t s = 0; s < betas.size(0); ++s) {
        betas_.emplace_back(betas[s].data_ptr<float>(), betas[s].data_ptr<float>() + betas.size(1));
      }
      auto rest = net_->speaker_rest_pose.to(torch::kCPU, torch::kFloat32).contiguous();
      auto mean = net_->normalizer_mean.to(torch::kCPU, torch::kFloat32).contiguous();
      for (int64_t s = 0; s < rest.size(0); ++s) {
        // An all-zero row (a model built in memory, never trained) is no
        // pose: such a speaker rests at the mean.
        const auto& row = rest[s].abs().sum().item<float>() > 0 ? rest[s] : mean;
        rest_poses_.emplace_back(row.data_ptr<float>(), row.data_ptr<float>() + row.size(0));
      }
      net_->eval();
      net_->to(device_);
      if (precision_ == "bf16") {
        // The transformers hold nearly all the compute; the conv RVQ and the
        // CMTs' own conv speech encoder stay in fp32 (cheap, and closest to
        // the reference output).
        for (int part = 0; part < nn::kNumParts; ++part) net_->cmt(part)->to(torch::kBFloat16);
        for (int part = 0; part < nn::kNumStyledParts; ++part) net_->srt(part)->to(torch::kBFloat16);
      }
      generator_ = std::make_unique<WindowGenerator>(net_);
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("cannot place the model on ", device_name_, ": ", e.what()));
    }
    return absl::OkStatus();
  }

  const ModelConfig& config() const override { return net_->config(); }
  std::string device() const override { return device_name_; }
  std::string precision() const override { return precision_; }
  std::string fingerprint() const override { return fingerprint_; }
  bool needs_mel() const override { return config().speech.kind == "whisper_base"; }
  std::vector<float> SpeakerBetas(int index) const override {
    return index >= 0 && index < static_cast<int>(betas_.size()) ? betas_[index] : std::vector<float>();
  }
  std::vector<float> RestPose(int index) const override {
    return index >= 0 && index < static_cast<int>(rest_poses_.size()) ? rest_poses_[index] : std::vector<float>();
  }

  absl::StatusOr<std::unique_ptr<StyleEncoding>> BeginStyles(absl::Span<const StyleReference> references) override {
    if (references.empty()) return absl::InvalidArgumentError("no style reference");
    std::vector<TorchStyleEncoding::Reference> encoded(references.size());
    for (size_t i = 0; i < references.size(); ++i) {
      const std::string name = references.size() == 1 ? "style reference" : absl::StrCat("style reference ", i);
      const motion::MotionClip& clip = references[i].clip;
      PERSONA_RETURN_IF_ERROR(ValidateStyleClip(clip, name));
      bool drives_any = false;
      for (int part = 0; part < nn::kNumStyledParts; ++part) drives_any = drives_any || references[i].parts[part];
      if (!drives_any) return absl::InvalidArgumentError(absl::StrCat(name, " drives no styled part"));
      encoded[i].parts = references[i].parts;
      encoded[i].features = motion::ClipToFeatures(clip);
    }
    return std::make_unique<TorchStyleEncoding>(net_, device_, std::move(encoded));
  }

  using GestureModel::GenerateWindows;
  absl::StatusOr<std::vector<WindowResult>> GenerateWindows(absl::Span<const WindowRequest> requests,
                                                            BatchTimings* timings,
                                                            const BetweenSteps& between_steps) override {
    const auto start = std::chrono::steady_clock::now();
    for (size_t i = 0; i < requests.size(); ++i) {
      PERSONA_RETURN_IF_ERROR(Annotate(ValidateRequest(requests[i]), absl::StrCat("window request ", i)));
    }
    std::vector<WindowResult> results(requests.size());
    std::vector<size_t> all(requests.size());
    std::iota(all.begin(), all.end(), 0);
    BatchTimings total;
    PERSONA_RETURN_IF_ERROR(RunGroupParallel(requests, all, between_steps, &results, &total));
    total.total_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (timings != nullptr) *timings = total;
    return results;
  }

 private:
  absl::Status ValidateRequest(const WindowRequest& request) const {
    const ModelConfig& c = config();
    const size_t frames = static_cast<size_t>(c.window_frames);
    PERSONA_RETURN_IF_ERROR(ValidateDecoding(request.decoding));
    if (request.speaker_index < 0 || request.speaker_index >= c.num_speakers()) {
      return absl::InvalidArgumentError(absl::StrCat("speaker index ", request.speaker_index,
                                                     " out of range [0, ", c.num_speakers(), ")"));
    }
    if (request.audio_features.size() != frames * audio::kFrameFeatureDims) {
      return absl::InvalidArgumentError(absl::StrCat("audio_features has ", request.audio_features.size(),
                                                     " values, expected ", frames, " x ",
                                                     audio::kFrameFeatureDims));
    }
    if (!request.word_ids.empty() && request.word_ids.size() != frames) {
      return absl::InvalidArgumentError(absl::StrCat("word_ids has ", request.word_ids.size(),
                                                     " entries, expected 0 or ", frames));
    }
    for (int32_t id : request.word_ids) {
      if (id < 0 || id > c.text_buckets) return absl::InvalidArgumentError("word id out of range");
    }
    if (needs_mel() && (request.mel_frames.empty() || request.mel_frames.size() % kMelBins != 0)) {
      return absl::InvalidArgumentError("the Whisper speech encoder needs mel_frames (x 80)");
    }
    const size_t locked = request.locked_tokens[0].size();
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      const auto& tokens = request.locked_tokens[part];
      if (tokens.size() != locked || tokens.size() > static_cast<size_t>(c.tokens_per_window())) {
        return absl::InvalidArgumentError(absl::StrCat("locked_tokens[", part, "] has ", tokens.size(),
                                                       " tokens; every part must lock the same number, at most ",
                                                       c.tokens_per_window()));
      }
      for (int32_t token : tokens) {
        if (token < 0 || token >= c.rvq.num_codes) {
          return absl::InvalidArgumentError(absl::StrCat("locked token ", token, " out of range [0, ",
                                                         c.rvq.num_codes, ")"));
        }
      }
      const auto& style = request.locked_style_tokens[part];
      const size_t expected = part < nn::kNumStyledParts ? locked * c.rvq.num_style_layers() : 0;
      if (!style.empty() && style.size() != expected) {
        return absl::InvalidArgumentError(absl::StrCat("locked_style_tokens[", part, "] has ", style.size(),
                                                       " tokens, expected 0 or ", expected));
      }
      for (int32_t token : style) {
        if (token < 0 || token >= c.rvq.num_codes) {
          return absl::InvalidArgumentError(absl::StrCat("locked style token ", token, " out of range [0, ",
                                                         c.rvq.num_codes, ")"));
        }
      }
    }
    if (request.style != nullptr && dynamic_cast<const TorchStyleCondition*>(request.style.get()) == nullptr) {
      return absl::InvalidArgumentError("style condition was not made by this model");
    }
    if (request.decoding.steps < 1) return absl::InvalidArgumentError("decoding steps must be >= 1");
    return absl::OkStatus();
  }

  // On CPU, splits the group across the intra-op threads: each thread runs
  // its share of the batch with single-threaded operators. The decoding
  // loop's small operators do not parallelise well inside, but independent
  // windows do (docs/performance.md). Results do not depend on the split:
  // every sample's noise is keyed by its own seed (CounterNoise).
  absl::Status RunGroupParallel(absl::Span<const WindowRequest> requests, const std::vector<size_t>& group,
                                const BetweenSteps& between_steps, std::vector<WindowResult>* results,
                                BatchTimings* timings) {
    const int64_t chunks =
        device_.is_cpu() ? std::min<int64_t>(at::get_num_threads(), static_cast<int64_t>(group.size())) : 1;
    // A lone window runs on all the threads: the grouped transformers split
    // its guided rows across them (nn::GroupedContentTransformer).
    // Only an unsplit call pauses between steps: the chunks run on the
    // intra-op pool, not on the caller's thread.
    if (chunks <= 1) return RunGroup(requests, group, between_steps, results, timings);
    std::vector<absl::Status> statuses(chunks);
    std::vector<BatchTimings> chunk_timings(chunks);
    at::parallel_for(0, chunks, 1, [&](int64_t begin, int64_t end) {
      for (int64_t c = begin; c < end; ++c) {
        const size_t from = group.size() * c / chunks, to = group.size() * (c + 1) / chunks;
        std::vector<size_t> part(group.begin() + from, group.begin() + to);
        statuses[c] = RunGroup(requests, part, BetweenSteps(), results, &chunk_timings[c]);
      }
    });
    for (int64_t c = 0; c < chunks; ++c) {
      PERSONA_RETURN_IF_ERROR(statuses[c]);
      // Chunks ran side by side: report the slowest, not the sum.
      timings->speech_seconds = std::max(timings->speech_seconds, chunk_timings[c].speech_seconds);
      timings->cmt_seconds = std::max(timings->cmt_seconds, chunk_timings[c].cmt_seconds);
      timings->srt_seconds = std::max(timings->srt_seconds, chunk_timings[c].srt_seconds);
      timings->decode_seconds = std::max(timings->decode_seconds, chunk_timings[c].decode_seconds);
    }
    return absl::OkStatus();
  }

  absl::Status RunGroup(absl::Span<const WindowRequest> requests, const std::vector<size_t>& group,
                        const BetweenSteps& between_steps, std::vector<WindowResult>* results,
                        BatchTimings* timings) {
    const ModelConfig& c = config();
    const int64_t batch = static_cast<int64_t>(group.size());
    const int64_t frames = c.window_frames, tokens = c.tokens_per_window();
    try {
      torch::InferenceMode guard;
      GenerationBatch input;
      std::vector<torch::Tensor> features, words, styles;
      std::vector<int64_t> speakers;
      // Per request (parts, speakers), only when some style reference mixes
      // speakers for its parts; otherwise generation takes one-hot rows of
      // `speakers` and nothing is built per window here.
      std::vector<torch::Tensor> cmt_speakers;
      bool mixed_speakers = false;
      for (size_t index : group) {
        const auto* style = static_cast<const TorchStyleCondition*>(requests[index].style.get());
        mixed_speakers = mixed_speakers || (style != nullptr && style->speaker_weights().defined());
      }
      std::vector<bool> has_style;
      bool any_words = false;
      int64_t mel_rows = 0;
      for (size_t index : group) {
        any_words = any_words || !requests[index].word_ids.empty();
        mel_rows = std::max<int64_t>(mel_rows, requests[index].mel_frames.size() / kMelBins);
      }
      std::vector<torch::Tensor> mels;
      std::vector<std::vector<torch::Tensor>> locked_rows(motion::kNumBodyParts);
      std::vector<std::vector<torch::Tensor>> locked_style_rows(nn::kNumStyledParts);
      const int64_t style_layers = c.rvq.num_style_layers();
      bool any_locked_style = false;
      for (size_t index : group) any_locked_style = any_locked_style || !requests[index].locked_style_tokens[0].empty();
      for (size_t index : group) {
        const WindowRequest& r = requests[index];
        features.push_back(torch::from_blob(const_cast<float*>(r.audio_features.data()),
                                            {frames, audio::kFrameFeatureDims}, torch::kFloat32));
        if (any_words) {
          words.push_back(r.word_ids.empty()
                              ? torch::zeros({frames}, torch::kLong)
                              : torch::from_blob(const_cast<int32_t*>(r.word_ids.data()), {frames}, torch::kInt32)
                                    .to(torch::kLong));
        }
        if (needs_mel()) {
          auto mel = torch::zeros({mel_rows, kMelBins});
          const int64_t rows = static_cast<int64_t>(r.mel_frames.size() / kMelBins);
          mel.narrow(0, 0, rows).copy_(torch::from_blob(const_cast<float*>(r.mel_frames.data()),
                                                         {rows, kMelBins}, torch::kFloat32));
          mels.push_back(mel);
        }
        speakers.push_back(r.speaker_index);
        if (mixed_speakers) {
          auto rows = torch::zeros({motion::kNumBodyParts, c.num_speakers()});
          rows.select(1, r.speaker_index).fill_(1);
          const auto* style = static_cast<const TorchStyleCondition*>(r.style.get());
          for (int part = 0; style != nullptr && part < nn::kNumStyledParts; ++part) {
            if (!style->drives(part) || !style->speaker_weights().defined()) continue;
            rows[part].copy_(style->speaker_weights()[part]);
          }
          cmt_speakers.push_back(rows);
        }
        if (r.style != nullptr) {
          const auto* style = static_cast<const TorchStyleCondition*>(r.style.get());
          auto global = style->global_style();
          for (int part = 0; part < nn::kNumStyledParts; ++part) {
            if (style->drives(part)) continue;
            if (global.is_same(style->global_style())) global = global.clone();
            global[part].copy_(net_->default_style[r.speaker_index][part].to(torch::kCPU, torch::kFloat32));
          }
          styles.push_back(global);
          has_style.push_back(true);
        } else {
          const bool speaker_style = c.speakers[r.speaker_index].has_default_style;
          styles.push_back(net_->default_style[r.speaker_index].to(torch::kCPU, torch::kFloat32));
          has_style.push_back(speaker_style);
        }
        for (int part = 0; part < motion::kNumBodyParts; ++part) {
          auto row = torch::full({tokens}, -1, torch::kLong);
          const auto& given = r.locked_tokens[part];
          for (size_t t = 0; t < given.size(); ++t) row[static_cast<int64_t>(t)] = given[t];
          locked_rows[part].push_back(row);
          if (any_locked_style && part < nn::kNumStyledParts) {
            auto style_row = torch::full({tokens, style_layers}, -1, torch::kLong);
            const auto& style = r.locked_style_tokens[part];
            auto* out = style_row.data_ptr<int64_t>();
            for (size_t i = 0; i < style.size(); ++i) out[i] = style[i];
            locked_style_rows[part].push_back(style_row);
          }
        }
        input.seeds.push_back(r.seed);
      }
      input.frame_features = torch::stack(features).to(device_);
      if (any_words) input.word_ids = torch::stack(words).to(device_);
      if (needs_mel()) input.mel = torch::stack(mels).to(device_);
      input.speaker = torch::tensor(speakers, torch::kLong).to(device_);
      if (mixed_speakers) input.cmt_speaker_weights = torch::stack(cmt_speakers, 1).to(device_);
      input.global_style = torch::stack(styles).to(device_);
      auto style_flags = torch::zeros({batch}, torch::kBool);
      for (int64_t b = 0; b < batch; ++b) style_flags[b] = static_cast<bool>(has_style[b]);
      input.has_style = style_flags.to(device_);
      for (int part = 0; part < motion::kNumBodyParts; ++part) {
        input.locked_tokens.push_back(torch::stack(locked_rows[part]).to(device_));
        if (any_locked_style && part < nn::kNumStyledParts) {
          input.locked_style_tokens.push_back(torch::stack(locked_style_rows[part]).to(device_));
        }
      }
      for (size_t index : group) input.params.push_back(requests[index].decoding);
      input.between_steps = between_steps;

      GenerationResult output = generator_->Generate(input);
      auto motion = output.features.to(torch::kCPU, torch::kFloat32).contiguous();
      std::vector<torch::Tensor> content, style;
      for (const auto& part_tokens : output.content_tokens) {
        content.push_back(part_tokens.to(torch::kCPU, torch::kInt32).contiguous());
      }
      for (const auto& part_tokens : output.style_tokens) {
        style.push_back(part_tokens.to(torch::kCPU, torch::kInt32).contiguous());
      }
      for (int64_t b = 0; b < batch; ++b) {
        WindowResult& result = (*results)[group[b]];
        const float* rows = motion[b].data_ptr<float>();
        result.motion_features.assign(rows, rows + frames * motion::kFrameFeatureDims);
        for (int part = 0; part < motion::kNumBodyParts; ++part) {
          const int32_t* ids = content[part][b].data_ptr<int32_t>();
          result.content_tokens[part].assign(ids, ids + tokens);
          if (part < nn::kNumStyledParts) {
            const int32_t* style_ids = style[part][b].data_ptr<int32_t>();
            result.style_tokens[part].assign(style_ids, style_ids + tokens * style_layers);
          }
        }
      }
      timings->speech_seconds += output.timings.speech_seconds;
      timings->cmt_seconds += output.timings.cmt_seconds;
      timings->srt_seconds += output.timings.srt_seconds;
      timings->decode_seconds += output.timings.decode_seconds;
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("generation failed: ", e.what()));
    }
    return absl::OkStatus();
  }

  nn::PersonaNet net_;
  std::unique_ptr<WindowGenerator> generator_;  // Built after placement and precision.
  std::vector<std::vector<float>> betas_;  // Per speaker, read once (CPU).
  std::vector<std::vector<float>> rest_poses_;  // Per speaker, read once (CPU).
  torch::Device device_;
  std::string device_name_;
  std::string precision_;
  std::string fingerprint_;
};

absl::StatusOr<std::unique_ptr<GestureModel>> Wrap(nn::PersonaNet net, const ModelLoadOptions& options,
                                                   const std::string& weights_fingerprint) {
  PERSONA_ASSIGN_OR_RETURN(torch::Device device, ParseTorchDevice(options.device));
  if (options.precision != "fp32" && options.precision != "bf16") {
    return absl::InvalidArgumentError(
        absl::StrCat("precision '", options.precision, "' is not supported (fp32 or bf16)"));
  }
  auto model = std::make_unique<TorchGestureModel>(std::move(net), device, options.device, options.precision,
                                                   weights_fingerprint);
  PERSONA_RETURN_IF_ERROR(model->Prepare());
  return std::unique_ptr<GestureModel>(std::move(model));
}

}  // namespace

absl::StatusOr<c10::Device> ParseTorchDevice(const std::string& text) {
  const std::string device = absl::AsciiStrToLower(text);
  if (device == "cpu") return torch::Device(torch::kCPU);
  if (device.rfind("cuda", 0) == 0) {
    int index = 0;
    if (device.size() > 4 && (device[4] != ':' || !absl::SimpleAtoi(device.substr(5), &index))) {
      return absl::InvalidArgumentError(absl::StrCat("bad device '", text, "' (cpu or cuda:N)"));
    }
    if (!torch::cuda::is_available()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "device ", text, " requested but this libtorch build has no CUDA (Debian's libtorch is "
          "CPU-only; use the CUDA image, see docs/operations.md)"));
    }
    if (index >= static_cast<int>(torch::cuda::device_count())) {
      return absl::InvalidArgumentError(absl::StrCat("device ", text, ": only ",
                                                     torch::cuda::device_count(), " CUDA devices"));
    }
    return torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(index));
  }
  return absl::InvalidArgumentError(absl::StrCat("bad device '", text, "' (cpu or cuda:N)"));
}

absl::StatusOr<std::unique_ptr<GestureModel>> LoadGestureModel(const std::string& model_dir,
                                                                const ModelLoadOptions& options) {
  PERSONA_ASSIGN_OR_RETURN(ModelFiles files, ReadModelDirectory(model_dir));
  PERSONA_ASSIGN_OR_RETURN(nn::PersonaNet net,
                           LoadPersonaNet(files.config_json, files.safetensors_bytes, files.weights_path));
  return Wrap(std::move(net), options, ModelFingerprint(files.config_json, files.safetensors_bytes));
}

absl::StatusOr<std::unique_ptr<GestureModel>> LoadGestureModelFromMemory(
    const std::string& config_json, const std::string& safetensors_bytes, const std::string& source,
    const ModelLoadOptions& options) {
  PERSONA_ASSIGN_OR_RETURN(nn::PersonaNet net, LoadPersonaNet(config_json, safetensors_bytes, source));
  return Wrap(std::move(net), options, ModelFingerprint(config_json, safetensors_bytes));
}

absl::StatusOr<std::unique_ptr<GestureModel>> CreateRandomGestureModel(const ModelConfig& config,
                                                                       uint64_t seed,
                                                                       const ModelLoadOptions& options) {
  PERSONA_RETURN_IF_ERROR(ValidateConfig(config));
  try {
    torch::manual_seed(seed);
    nn::PersonaNet net(config);
    // Weights drawn from the seed: the config and seed name them.
    return Wrap(std::move(net), options, ModelFingerprint(ConfigToJson(config), absl::StrCat("random seed ", seed)));
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("cannot build the model: ", e.what()));
  }
}

}  // namespace persona::model
