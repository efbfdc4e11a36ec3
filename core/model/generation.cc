#include "core/model/generation.h"

#include "core/model/nn/grouped.h"
#include "core/motion/smplx_layout.h"

#include <torch/cuda.h>

#include <chrono>
#include <cmath>

namespace persona::model {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// On CUDA, waits for the device's queued work, so a phase's host clock
// covers its kernels and not only their launches (costs the overlap of one
// phase with the next: a few microseconds a phase). Nothing on CPU.
void SyncDevice(const torch::Device& device) {
  if (device.is_cuda()) torch::cuda::synchronize(device.index());
}

torch::Tensor GumbelFromUniform(const torch::Tensor& uniform) {
  return -torch::log(-torch::log(uniform.clamp(1e-20, 1.0 - 1e-7)));
}

// Masks `counts[b]` tokens per row among the candidates (finite score):
// a share `random_share` chosen uniformly at random, the rest those with
// the lowest score.
torch::Tensor ChooseMask(const torch::Tensor& scores, const torch::Tensor& counts,
                         double random_share, const torch::Tensor& uniform) {
  const auto candidates = torch::isfinite(scores);
  auto priority = scores.clone();
  if (random_share > 0) {
    auto random_counts = torch::round(counts.to(torch::kFloat32) * random_share).to(torch::kLong);
    // The random picks: candidates with the smallest uniform draws.
    auto draw = uniform.masked_fill(candidates.logical_not(), 2.0);
    auto draw_rank = draw.argsort(int64_t{1}).argsort(int64_t{1});
    auto forced = draw_rank.lt(random_counts.unsqueeze(1)).logical_and(candidates);
    priority = priority.masked_fill(forced, -INFINITY);
  }
  auto rank = priority.argsort(int64_t{1}).argsort(int64_t{1});
  return rank.lt(counts.unsqueeze(1)).logical_and(candidates);
}

}  // namespace

torch::Tensor OneHotSpeakerWeights(const torch::Tensor& speaker, int64_t num_speakers, int64_t parts) {
  return torch::one_hot(speaker, num_speakers).to(torch::kFloat32).unsqueeze(0).expand({parts, -1, -1}).contiguous();
}

torch::Tensor MeanPoseOfParts(nn::PersonaNet& net, const torch::Tensor& normalized_features,
                              const std::vector<bool>& parts) {
  auto split = net->SplitParts(normalized_features.mean(1, /*keepdim=*/true));
  std::vector<torch::Tensor> chosen;
  for (size_t part = 0; part < parts.size() && part < split.size(); ++part) {
    if (parts[part]) chosen.push_back(split[part].flatten(1));
  }
  return torch::cat(chosen, 1);
}

torch::Tensor ReferenceSpeakerWeights(const torch::Tensor& reference, const torch::Tensor& speakers,
                                      const std::vector<bool>& known, double temperature) {
  std::vector<int64_t> known_index;
  for (size_t speaker = 0; speaker < known.size(); ++speaker) {
    if (known[speaker]) known_index.push_back(static_cast<int64_t>(speaker));
  }
  const auto index = torch::tensor(known_index, torch::kLong);
  auto candidates = speakers.to(torch::kFloat32).index_select(0, index);
  auto distance = (candidates - reference.to(torch::kFloat32).view({1, -1})).pow(2).sum(1);  // (known)
  const int64_t count = candidates.size(0);
  double scale = 1.0;
  if (count > 1) {
    // The typical squared distance from a speaker to its nearest other one
    // (the median: one outlying speaker does not blur the rest).
    auto between = torch::cdist(candidates.unsqueeze(0), candidates.unsqueeze(0)).squeeze(0).pow(2);
    between = between + torch::diag(torch::full({count}, INFINITY));
    scale = std::get<0>(between.min(1)).median().item<double>();
  }
  auto weights = torch::softmax(-distance / std::max(temperature * scale, 1e-12), 0);
  return torch::zeros({static_cast<int64_t>(known.size())}).index_copy(0, index, weights);
}

torch::Tensor ResembledSpeakers(nn::PersonaNet& net, const torch::Tensor& normalized_features,
                                const std::vector<bool>& parts, const std::vector<bool>& known) {
  auto speaker_poses = net->Normalize(net->speaker_rest_pose.unsqueeze(1));  // (speakers, 1, 421)
  return ReferenceSpeakerWeights(MeanPoseOfParts(net, normalized_features, parts)[0].cpu(),
                                 MeanPoseOfParts(net, speaker_poses, parts).cpu(), known,
                                 kReferenceSpeakerTemperature);
}

torch::Tensor GuidanceMix(const torch::Tensor& conditional, const torch::Tensor& unconditional,
                          double scale) {
  return unconditional + scale * (conditional - unconditional);
}

torch::Tensor GuidedContentLogits(const nn::GroupedContentTransformer& cmt, const torch::Tensor& ids,
                                  const torch::Tensor& speech, const torch::Tensor& speaker_weights,
                                  double scale) {
  const int64_t samples = ids.size(1);
  const auto flags = torch::TensorOptions().dtype(torch::kBool).device(ids.device());
  if (scale == 1.0) {
    return cmt.forward(ids, speech, speaker_weights, torch::ones({samples}, flags)).to(torch::kFloat32);
  }
  auto use_condition = torch::cat({torch::ones({samples}, flags), torch::zeros({samples}, flags)});
  auto logits = cmt.forward(torch::cat({ids, ids}, 1), torch::cat({speech, speech}),
                            torch::cat({speaker_weights, speaker_weights}, 1), use_condition)
                    .to(torch::kFloat32);
  return GuidanceMix(logits.narrow(1, 0, samples), logits.narrow(1, samples, samples), scale);
}

int64_t MaskedCount(int step, int steps, int64_t free_tokens) {
  if (free_tokens <= 0) return 0;
  const double t = steps <= 1 ? 1.0 : static_cast<double>(step) / (steps - 1);
  const int64_t count = std::llround(std::cos(M_PI / 2 * t) * static_cast<double>(free_tokens));
  return std::max<int64_t>(1, std::min(count, free_tokens));
}

torch::Tensor SemanticScore(const torch::Tensor& semantic_logits) {
  const double classes = static_cast<double>(semantic_logits.size(-1));
  auto top = std::get<0>(torch::softmax(semantic_logits.to(torch::kFloat32), -1).max(-1));
  return ((top - 1.0 / classes) / (1.0 - 1.0 / classes)).clamp(0.0, 1.0);
}

torch::Tensor AllowedContentCodes(nn::RvqVaeImpl& rvq, const torch::Tensor& semantic_logits) {
  const int64_t samples = semantic_logits.size(0), tokens = semantic_logits.size(1);
  auto body = rvq.RegionMask(semantic_logits.reshape({samples * tokens, -1}))
                  .view({1, samples, tokens, -1})
                  .expand({nn::kNumParts - 1, samples, tokens, rvq.config().rvq.num_codes});
  auto face = torch::ones({1, samples, tokens, rvq.config().rvq.num_codes}, body.options());
  return torch::cat({body, face});
}

torch::Tensor SampleFromTopK(const torch::Tensor& logits, double filter, double temperature,
                             CounterNoise& noise_source) {
  const int64_t vocabulary = logits.size(-1);
  const int64_t k = std::max<int64_t>(1, static_cast<int64_t>(std::ceil((1.0 - filter) * vocabulary)));
  auto [values, indices] = logits.topk(k, -1);
  auto noise = GumbelFromUniform(noise_source.NextUniformParts(logits.size(0), {logits.size(2), k}));
  auto choice = (values / std::max(temperature, 1e-10) + noise).argmax(-1, /*keepdim=*/true);
  return indices.gather(-1, choice).squeeze(-1);
}


namespace {

// Iterative masked decoding of every part's content tokens at once (section
// 3.2.1; MoMask's generate() with locked tokens as in its edit()).
torch::Tensor DecodeContent(const nn::GroupedContentTransformer& cmt, const GenerationBatch& batch,
                            const torch::Tensor& speech, const torch::Tensor& semantic,
                            const torch::Tensor& allowed_codes, CounterNoise& noise,
                            const std::function<void(int, int, const torch::Tensor&, const torch::Tensor&)>& observer) {
  const DecodingOptions& params = batch.params;
  auto locked_ids = torch::stack(batch.locked_tokens);  // (P, B, T)
  const int64_t parts = locked_ids.size(0), samples = locked_ids.size(1), tokens = locked_ids.size(2);
  const torch::Device device = locked_ids.device();
  auto locked = locked_ids.ge(0);
  auto ids = torch::where(locked, locked_ids, torch::full_like(locked_ids, cmt.mask_id()));
  // Scores: +inf never re-masks (locked, or fixed at an earlier step).
  auto scores = torch::zeros({parts, samples, tokens}, torch::TensorOptions().device(device)).masked_fill(locked, INFINITY);
  const auto speaker_weights = batch.cmt_speaker_weights.defined()
                                   ? batch.cmt_speaker_weights
                                   : OneHotSpeakerWeights(batch.speaker, cmt.num_speakers(), parts);
  // Every part locks the same tokens of a sample, so counts are per sample.
  auto free_tensor = locked[0].logical_not().sum(1).cpu();
  std::vector<int64_t> free_counts(free_tensor.data_ptr<int64_t>(), free_tensor.data_ptr<int64_t>() + samples);
  auto semantic_rows = semantic.unsqueeze(0);  // (1, B, T), shared by the parts

  // Every step's re-masked count per sample, repeated for each part's rows
  // (P x B, part-major) and moved to the device once: the loop copies
  // nothing from the host.
  std::vector<int64_t> counts;
  for (int step = 0; step < params.steps; ++step) {
    for (int64_t b = 0; b < samples; ++b) counts.push_back(MaskedCount(step, params.steps, free_counts[b]));
  }
  const auto step_counts =
      torch::tensor(counts, torch::kLong).view({params.steps, samples}).repeat({1, parts}).to(device);

  for (int step = 0; step < params.steps; ++step) {
    const double t = params.steps <= 1 ? 1.0 : static_cast<double>(step) / (params.steps - 1);
    const auto row_counts = step_counts[step];
    auto is_mask = ChooseMask(scores.view({parts * samples, tokens}), row_counts, params.remask_random,
                              noise.NextUniformParts(parts, {tokens}).reshape({parts * samples, tokens}))
                       .view({parts, samples, tokens});
    ids = ids.masked_fill(is_mask, cmt.mask_id());
    if (observer) {
      for (int64_t part = 0; part < parts; ++part) observer(static_cast<int>(part), step, ids[part], is_mask[part]);
    }
    auto logits = GuidedContentLogits(cmt, ids, speech, speaker_weights, params.cmt_cfg_scale);
    if (allowed_codes.defined()) logits = logits.masked_fill(allowed_codes.logical_not(), -INFINITY);
    auto predicted = SampleFromTopK(logits, params.topk_filter, params.temperature, noise);
    ids = torch::where(is_mask, predicted, ids);
    // Confidence from the unfiltered guided distribution (as MoMask):
    // exp(logit - logsumexp) without materialising the softmax.
    auto confidence =
        torch::exp(logits.gather(-1, predicted.unsqueeze(-1)).squeeze(-1) - torch::logsumexp(logits, -1));
    auto remask_score = params.remask_alpha * semantic_rows * (1.0 - t) + params.remask_beta * confidence;
    scores = torch::where(is_mask, remask_score, torch::full_like(scores, INFINITY));
  }
  return ids;
}

// The style layers of every styled part, one Style Residual Transformer
// step per layer. content (P, B, T) -> (P, B, T, layers).
torch::Tensor DecodeStyle(const nn::GroupedStyleTransformer& srt, const GenerationBatch& batch,
                          const torch::Tensor& content, CounterNoise& noise) {
  const DecodingOptions& params = batch.params;
  const int64_t samples = content.size(1);
  auto history = srt.InputEmbedding(content);
  auto global2 = torch::cat({batch.global_style, batch.global_style});
  auto both = torch::cat({batch.has_style, torch::zeros_like(batch.has_style)});
  std::vector<torch::Tensor> layers;
  for (int64_t layer = 0; layer < srt.num_style_layers(); ++layer) {
    auto both_logits = srt.forward(torch::cat({history, history}, 1), layer, global2, both).to(torch::kFloat32);
    auto logits = GuidanceMix(both_logits.narrow(1, 0, samples), both_logits.narrow(1, samples, samples),
                              params.srt_cfg_scale);
    auto predicted = SampleFromTopK(logits, params.topk_filter, params.temperature, noise);
    if (!batch.locked_style_tokens.empty()) {
      // (P, B, T) of this layer: the locked prefix keeps its tokens.
      std::vector<torch::Tensor> locked;
      for (const torch::Tensor& part : batch.locked_style_tokens) locked.push_back(part.select(2, layer));
      auto locked_layer = torch::stack(locked);
      predicted = torch::where(locked_layer.ge(0), locked_layer, predicted);
    }
    layers.push_back(predicted);
    history = srt.AddLayer(history, predicted, layer);
  }
  return torch::stack(layers, 3);
}

}  // namespace

torch::Tensor SmoothBody(const torch::Tensor& features, double sigma_frames) {
  if (sigma_frames <= 0) return features;
  const int64_t radius = static_cast<int64_t>(std::ceil(3 * sigma_frames));
  std::vector<float> taps;
  double sum = 0;
  for (int64_t i = -radius; i <= radius; ++i) {
    taps.push_back(static_cast<float>(std::exp(-0.5 * i * i / (sigma_frames * sigma_frames))));
    sum += taps.back();
  }
  for (float& tap : taps) tap = static_cast<float>(tap / sum);
  const int64_t body = motion::kFaceOffset;
  auto x = features.narrow(-1, 0, body).transpose(1, 2);  // (B, body, W)
  const int64_t batch = x.size(0), frames = x.size(2);
  auto padded = torch::nn::functional::pad(
      x.reshape({batch * body, 1, frames}),
      torch::nn::functional::PadFuncOptions({radius, radius}).mode(torch::kReplicate));
  auto kernel = torch::tensor(taps, features.options()).view({1, 1, -1});
  auto smoothed = torch::conv1d(padded, kernel).view({batch, body, frames}).transpose(1, 2);
  return torch::cat({smoothed, features.narrow(-1, body, features.size(-1) - body)}, -1);
}

torch::Tensor DecodeTokens(nn::PersonaNet& net, const std::vector<torch::Tensor>& content_tokens,
                           const std::vector<torch::Tensor>& style_tokens, const torch::Tensor& speech) {
  auto& rvq = net->rvq();
  std::vector<torch::Tensor> content, style;
  for (int part = 0; part < nn::kNumParts; ++part) {
    content.push_back(rvq->ContentLatent(part, content_tokens[part]).to(speech.dtype()));
    if (part < nn::kNumStyledParts) {
      style.push_back(rvq->StyleLatent(part, style_tokens[part]).to(speech.dtype()));
    } else {
      style.push_back(torch::zeros_like(content.back()));
    }
  }
  return net->Denormalize(net->JoinParts(rvq->Decode(content, style, speech)));
}

int64_t StyleChunkTokens(const ModelConfig& config) {
  constexpr double kChunkShareOfWindow = 0.375;
  return std::max<int64_t>(1, std::llround(kChunkShareOfWindow * config.tokens_per_window()));
}

int64_t MotionEncoderContextFrames(const ModelConfig& config) {
  int64_t dilations = 0;
  for (int64_t i = 0, dilation = 1; i < config.rvq.depth; ++i, dilation *= config.rvq.dilation_growth) {
    dilations += dilation;
  }
  // Input conv (kernel 3); per level a stride-2 conv (kernel 4) and the
  // dilated residual blocks at the new rate; output conv (kernel 3).
  int64_t radius = 1, rate = 1;
  for (int level = 0; level < config.rvq.down_t; ++level) {
    radius += 2 * rate;
    rate *= 2;
    radius += rate * dilations;
  }
  radius += rate;
  const int64_t step = config.downsample_factor();
  return (radius + step - 1) / step * step + step;
}

torch::Tensor SumChunkGlobalStyles(nn::PersonaNet& net, const std::vector<torch::Tensor>& indices,
                                   int64_t first_token, int64_t chunks, int64_t chunk) {
  std::vector<torch::Tensor> global;
  for (int part = 0; part < nn::kNumStyledParts; ++part) {
    auto style = indices[part].narrow(2, 1, indices[part].size(2) - 1).narrow(1, first_token, chunks * chunk);
    style = style.reshape({chunks, chunk, style.size(2)});
    global.push_back(net->srt(part)->GlobalStyle(style).to(torch::kFloat32).sum(0));
  }
  return torch::stack(global, 0);
}

WindowGenerator::WindowGenerator(nn::PersonaNet net) : net_(std::move(net)) {
  std::vector<nn::ContentMaskedTransformer> cmts;
  for (int part = 0; part < nn::kNumParts; ++part) cmts.push_back(net_->cmt(part));
  std::vector<nn::StyleResidualTransformer> srts;
  for (int part = 0; part < nn::kNumStyledParts; ++part) srts.push_back(net_->srt(part));
  cmt_ = std::make_unique<nn::GroupedContentTransformer>(cmts, net_->config().cmt);
  srt_ = std::make_unique<nn::GroupedStyleTransformer>(srts, net_->config().srt);
}

WindowGenerator::~WindowGenerator() = default;

GenerationResult WindowGenerator::Generate(const GenerationBatch& batch) { return Generate(batch, nullptr); }

GenerationResult WindowGenerator::Generate(const GenerationBatch& batch, const DecodeObserver& observer) {
  GenerationResult result;
  auto& rvq = net_->rvq();
  const int64_t samples = batch.frame_features.size(0);
  const int64_t tokens = batch.frame_features.size(1) / net_->config().downsample_factor();
  TORCH_CHECK(static_cast<int64_t>(batch.seeds.size()) == samples, "generation batch: ", batch.seeds.size(),
              " seeds for ", samples, " samples");
  const torch::Device device = batch.frame_features.device();

  auto start = Clock::now();
  auto speech = rvq->EncodeSpeech(batch.frame_features, batch.mel);
  auto semantic_logits = rvq->SemanticLogits(speech, rvq->EncodeText(batch.word_ids, samples, tokens));
  result.semantic_scores = SemanticScore(semantic_logits);

  auto cmt_speech = net_->CmtSpeech(batch.frame_features, speech);
  torch::Tensor allowed;
  if (batch.params.smoc_sampling) allowed = AllowedContentCodes(*rvq, semantic_logits);
  SyncDevice(device);
  result.timings.speech_seconds = SecondsSince(start);

  start = Clock::now();
  // Draws: each step's re-masking and sampling, then one per style layer.
  CounterNoise noise(batch.seeds, 2 * int64_t{batch.params.steps} + srt_->num_style_layers(), device);
  auto content = DecodeContent(*cmt_, batch, cmt_speech, result.semantic_scores, allowed, noise, observer);
  for (int part = 0; part < nn::kNumParts; ++part) result.content_tokens.push_back(content[part]);
  SyncDevice(device);
  result.timings.cmt_seconds = SecondsSince(start);

  start = Clock::now();
  auto style = DecodeStyle(*srt_, batch, content.narrow(0, 0, nn::kNumStyledParts), noise);
  for (int part = 0; part < nn::kNumStyledParts; ++part) result.style_tokens.push_back(style[part]);
  SyncDevice(device);
  result.timings.srt_seconds = SecondsSince(start);

  start = Clock::now();
  result.features = net_->WithSpeechFace(
      SmoothBody(DecodeTokens(net_, result.content_tokens, result.style_tokens, speech), batch.params.smoothing_frames),
      batch.frame_features, batch.speaker);
  SyncDevice(device);
  result.timings.decode_seconds = SecondsSince(start);
  return result;
}

}  // namespace persona::model
