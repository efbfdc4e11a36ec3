#include "core/model/generation.h"

#include "core/model/counter_noise.h"
#include "core/model/nn/grouped.h"
#include "core/motion/smplx_layout.h"

#include <torch/cuda.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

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

// Masks `counts[r]` tokens per row r among the candidates (finite score):
// `random_counts[r]` of them chosen uniformly at random (the smallest
// `uniform` draws), the rest those with the lowest score.
torch::Tensor ChooseMask(const torch::Tensor& scores, const torch::Tensor& counts, const torch::Tensor& random_counts,
                         bool any_random, const torch::Tensor& uniform) {
  const auto candidates = torch::isfinite(scores);
  auto priority = scores.clone();
  if (any_random) {
    auto draw = uniform.masked_fill(candidates.logical_not(), 2.0);
    auto draw_rank = draw.argsort(int64_t{1}).argsort(int64_t{1});
    auto forced = draw_rank.lt(random_counts.unsqueeze(1)).logical_and(candidates);
    priority = priority.masked_fill(forced, -INFINITY);
  }
  auto rank = priority.argsort(int64_t{1}).argsort(int64_t{1});
  return rank.lt(counts.unsqueeze(1)).logical_and(candidates);
}

// One draw of top-k sampling noise, (P, B, K, T): element (p, k, t) of a
// sample is its k P T + p T + t-th value, so a sample's noise for its
// first keep[b] ranks does not depend on the batch's largest K.
torch::Tensor TopKUniform(CounterNoise& noise, int64_t parts, int64_t kept, int64_t tokens) {
  return noise.NextUniform({kept, parts, tokens}).permute({2, 0, 1, 3});
}

// (B) viewed to broadcast over a (P, B, ...) tensor of `dims` dimensions.
torch::Tensor PerSample(const torch::Tensor& values, int64_t dims) {
  std::vector<int64_t> shape(static_cast<size_t>(dims), 1);
  shape[1] = -1;
  return values.view(shape);
}

// Each sample's decoding settings, as (B) tensors on the device (made once
// per call: the loops copy nothing from the host).
struct SampleSettings {
  torch::Tensor cmt_scale, srt_scale;  // float
  bool cmt_unguided = true;            // Every cmt_scale is 1: one pass.
  torch::Tensor temperature;           // float
  torch::Tensor keep;                  // long: logits the top-k filter keeps
  int64_t max_keep = 1;
  torch::Tensor remask_alpha, remask_beta;  // float
};

SampleSettings MakeSettings(const std::vector<DecodingOptions>& params, int64_t vocabulary,
                            const torch::Device& device) {
  std::vector<float> cmt_scale, srt_scale, temperature, alpha, beta;
  std::vector<int64_t> keep;
  SampleSettings settings;
  for (const DecodingOptions& p : params) {
    cmt_scale.push_back(p.cmt_cfg_scale);
    srt_scale.push_back(p.srt_cfg_scale);
    temperature.push_back(std::max(p.temperature, 1e-10f));
    alpha.push_back(p.remask_alpha);
    beta.push_back(p.remask_beta);
    keep.push_back(TopKKept(p.topk_filter, vocabulary));
    settings.max_keep = std::max(settings.max_keep, keep.back());
    settings.cmt_unguided = settings.cmt_unguided && p.cmt_cfg_scale == 1.0f;
  }
  const auto on = [&device](const auto& values, torch::Dtype type) {
    return torch::tensor(values, torch::TensorOptions().dtype(type)).to(device);
  };
  settings.cmt_scale = on(cmt_scale, torch::kFloat32);
  settings.srt_scale = on(srt_scale, torch::kFloat32);
  settings.temperature = on(temperature, torch::kFloat32);
  settings.keep = on(keep, torch::kLong);
  settings.remask_alpha = on(alpha, torch::kFloat32);
  settings.remask_beta = on(beta, torch::kFloat32);
  return settings;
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
                          const torch::Tensor& scale) {
  const auto per_sample = PerSample(scale, conditional.dim());
  return torch::where(per_sample.eq(1.0f), conditional,
                      unconditional + per_sample * (conditional - unconditional));
}

torch::Tensor GuidedContentLogits(const nn::GroupedContentTransformer& cmt, const torch::Tensor& ids,
                                  const torch::Tensor& speech, const torch::Tensor& speaker_weights,
                                  const torch::Tensor& scale, bool every_scale_is_one) {
  const int64_t samples = ids.size(1);
  const auto flags = torch::TensorOptions().dtype(torch::kBool).device(ids.device());
  if (every_scale_is_one) {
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
  // A single step decodes every free token (t = 0, as MoMask's linspace).
  const double t = steps <= 1 ? 0.0 : static_cast<double>(step) / (steps - 1);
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

int64_t TopKKept(double filter, int64_t vocabulary) {
  return std::max<int64_t>(1, static_cast<int64_t>(std::ceil((1.0 - filter) * vocabulary)));
}

torch::Tensor SampleFromTopK(const torch::Tensor& logits, const torch::Tensor& keep, const torch::Tensor& temperature,
                             const torch::Tensor& uniform) {
  const int64_t kept = uniform.size(2);
  auto [values, indices] = logits.topk(kept, -1);  // (P, B, T, K), largest first
  auto rank = torch::arange(kept, keep.options()).view({1, 1, 1, kept});
  values = values.masked_fill(rank.ge(PerSample(keep, 4)), -INFINITY);
  auto noise = GumbelFromUniform(uniform.transpose(2, 3));
  auto choice = (values / PerSample(temperature, 4) + noise).argmax(-1, /*keepdim=*/true);
  return indices.gather(-1, choice).squeeze(-1);
}

namespace {

// Iterative masked decoding of every part's content tokens at once (section
// 3.2.1; MoMask's generate() with locked tokens as in its edit()), each
// sample on its own schedule: a sample whose steps are done leaves the
// forward passes.
torch::Tensor DecodeContent(const nn::GroupedContentTransformer& cmt, const GenerationBatch& batch,
                            const SampleSettings& settings, const torch::Tensor& speech, const torch::Tensor& semantic,
                            const torch::Tensor& allowed_codes, CounterNoise& noise,
                            const std::function<void(int, int, const torch::Tensor&, const torch::Tensor&)>& observer) {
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

  // Each sample's schedule, every step's row of it made once on the host and
  // moved to the device once: re-masked and randomly re-masked counts
  // (repeated for each part's rows, P x B part-major) and the remaining
  // time 1 - t of the semantic term. A sample's rows take no part in a
  // step past its own last.
  int max_steps = 0;
  bool any_random = false;
  for (const DecodingOptions& p : batch.params) {
    max_steps = std::max(max_steps, p.steps);
    any_random = any_random || p.remask_random > 0;
  }
  std::vector<int64_t> counts, random_counts;
  std::vector<float> time_left;
  std::vector<std::vector<int64_t>> active(static_cast<size_t>(max_steps));
  for (int step = 0; step < max_steps; ++step) {
    for (int64_t b = 0; b < samples; ++b) {
      const DecodingOptions& p = batch.params[static_cast<size_t>(b)];
      // A window with every token locked (a resumed stream's replay) has
      // nothing to decode and takes no pass.
      const bool running = step < p.steps && free_counts[b] > 0;
      const int64_t count = running ? MaskedCount(step, p.steps, free_counts[b]) : 0;
      counts.push_back(count);
      // In float32, as the training's masking (torch::round, half to even).
      random_counts.push_back(static_cast<int64_t>(std::nearbyint(static_cast<float>(count) * p.remask_random)));
      const double t = p.steps <= 1 ? 0.0 : static_cast<double>(step) / (p.steps - 1);
      time_left.push_back(running ? static_cast<float>(1.0 - t) : 0.0f);
      if (running) active[static_cast<size_t>(step)].push_back(b);
    }
  }
  const auto long_options = torch::TensorOptions().dtype(torch::kLong);
  const auto step_counts =
      torch::tensor(counts, long_options).view({max_steps, samples}).repeat({1, parts}).to(device);
  const auto step_random_counts =
      torch::tensor(random_counts, long_options).view({max_steps, samples}).repeat({1, parts}).to(device);
  const auto step_time_left = torch::tensor(time_left).view({max_steps, 1, samples, 1}).to(device);
  std::vector<torch::Tensor> active_rows;
  for (const auto& rows : active) {
    active_rows.push_back(static_cast<int64_t>(rows.size()) == samples ? torch::Tensor()
                                                                       : torch::tensor(rows, long_options).to(device));
  }

  for (int step = 0; step < max_steps; ++step) {
    if (active[static_cast<size_t>(step)].empty()) continue;  // Nothing left to decode.
    if (step > 0 && batch.between_steps) batch.between_steps();
    noise.Seek(2 * int64_t{step});
    auto is_mask = ChooseMask(scores.view({parts * samples, tokens}), step_counts[step], step_random_counts[step],
                              any_random, noise.NextUniformParts(parts, {tokens}).reshape({parts * samples, tokens}))
                       .view({parts, samples, tokens});
    ids = ids.masked_fill(is_mask, cmt.mask_id());
    if (observer) {
      for (int64_t part = 0; part < parts; ++part) observer(static_cast<int>(part), step, ids[part], is_mask[part]);
    }
    auto uniform = TopKUniform(noise, parts, settings.max_keep, tokens);
    // The forward of the samples still decoding (all of them, usually).
    const torch::Tensor& rows = active_rows[static_cast<size_t>(step)];
    const auto pick = [&rows](const torch::Tensor& x, int64_t dim) { return rows.defined() ? x.index_select(dim, rows) : x; };
    auto step_ids = pick(ids, 1);
    auto logits = GuidedContentLogits(cmt, step_ids, pick(speech, 0), pick(speaker_weights, 1),
                                      pick(settings.cmt_scale, 0), settings.cmt_unguided);
    if (allowed_codes.defined()) logits = logits.masked_fill(pick(allowed_codes, 1).logical_not(), -INFINITY);
    auto predicted = SampleFromTopK(logits, pick(settings.keep, 0), pick(settings.temperature, 0), pick(uniform, 1));
    // Confidence from the unfiltered guided distribution (as MoMask):
    // exp(logit - logsumexp) without materialising the softmax.
    auto confidence =
        torch::exp(logits.gather(-1, predicted.unsqueeze(-1)).squeeze(-1) - torch::logsumexp(logits, -1));
    if (rows.defined()) {
      // Rows past their last step are never masked: what they hold is kept.
      predicted = ids.index_copy(1, rows, predicted);
      confidence = torch::zeros({parts, samples, tokens}, confidence.options()).index_copy(1, rows, confidence);
    }
    ids = torch::where(is_mask, predicted, ids);
    auto remask_score = PerSample(settings.remask_alpha, 3) * semantic_rows * step_time_left[step] +
                        PerSample(settings.remask_beta, 3) * confidence;
    scores = torch::where(is_mask, remask_score, torch::full_like(scores, INFINITY));
  }
  return ids;
}

// The style layers of every styled part, one Style Residual Transformer
// step per layer. content (P, B, T) -> (P, B, T, layers).
torch::Tensor DecodeStyle(const nn::GroupedStyleTransformer& srt, const GenerationBatch& batch,
                          const SampleSettings& settings, const torch::Tensor& content, CounterNoise& noise) {
  const int64_t samples = content.size(1), parts = content.size(0), tokens = content.size(2);
  auto history = srt.InputEmbedding(content);
  auto global2 = torch::cat({batch.global_style, batch.global_style});
  auto both = torch::cat({batch.has_style, torch::zeros_like(batch.has_style)});
  std::vector<torch::Tensor> layers;
  for (int64_t layer = 0; layer < srt.num_style_layers(); ++layer) {
    if (batch.between_steps) batch.between_steps();
    auto both_logits = srt.forward(torch::cat({history, history}, 1), layer, global2, both).to(torch::kFloat32);
    auto logits = GuidanceMix(both_logits.narrow(1, 0, samples), both_logits.narrow(1, samples, samples),
                              settings.srt_scale);
    noise.Seek(kStyleNoiseDraw + layer);
    auto predicted = SampleFromTopK(logits, settings.keep, settings.temperature,
                                    TopKUniform(noise, parts, settings.max_keep, tokens));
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
  TORCH_CHECK(static_cast<int64_t>(batch.params.size()) == samples, "generation batch: ", batch.params.size(),
              " decoding settings for ", samples, " samples");
  const torch::Device device = batch.frame_features.device();

  auto start = Clock::now();
  auto speech = rvq->EncodeSpeech(batch.frame_features, batch.mel);
  auto semantic_logits = rvq->SemanticLogits(speech, rvq->EncodeText(batch.word_ids, samples, tokens));
  result.semantic_scores = SemanticScore(semantic_logits);

  auto cmt_speech = net_->CmtSpeech(batch.frame_features, speech);
  const SampleSettings settings = MakeSettings(batch.params, net_->config().rvq.num_codes, device);
  // SMoC sampling for the samples that ask for it; the others may draw any code.
  std::vector<uint8_t> free_sampling;
  for (const DecodingOptions& p : batch.params) free_sampling.push_back(p.smoc_sampling ? 0 : 1);
  torch::Tensor allowed;
  if (std::find(free_sampling.begin(), free_sampling.end(), 0) != free_sampling.end()) {
    allowed = AllowedContentCodes(*rvq, semantic_logits)
                  .logical_or(PerSample(torch::tensor(free_sampling, torch::kBool).to(device), 4));
  }
  SyncDevice(device);
  result.timings.speech_seconds = SecondsSince(start);

  start = Clock::now();
  // Draws at fixed indices: content step s at 2s and 2s + 1, style layer l
  // at kStyleNoiseDraw + l.
  CounterNoise noise(batch.seeds, kStyleNoiseDraw + srt_->num_style_layers(), device);
  auto content =
      DecodeContent(*cmt_, batch, settings, cmt_speech, result.semantic_scores, allowed, noise, observer);
  for (int part = 0; part < nn::kNumParts; ++part) result.content_tokens.push_back(content[part]);
  SyncDevice(device);
  result.timings.cmt_seconds = SecondsSince(start);

  start = Clock::now();
  auto style = DecodeStyle(*srt_, batch, settings, content.narrow(0, 0, nn::kNumStyledParts), noise);
  for (int part = 0; part < nn::kNumStyledParts; ++part) result.style_tokens.push_back(style[part]);
  SyncDevice(device);
  result.timings.srt_seconds = SecondsSince(start);

  start = Clock::now();
  // Each sample smoothed at its own width (one pass per distinct width).
  auto decoded = DecodeTokens(net_, result.content_tokens, result.style_tokens, speech);
  std::map<float, std::vector<int64_t>> by_width;
  for (int64_t b = 0; b < samples; ++b) by_width[batch.params[static_cast<size_t>(b)].smoothing_frames].push_back(b);
  if (by_width.size() == 1) {
    decoded = SmoothBody(decoded, by_width.begin()->first);
  } else {
    for (const auto& [width, rows] : by_width) {
      const auto index = torch::tensor(rows, torch::kLong).to(device);
      decoded = decoded.index_copy(0, index, SmoothBody(decoded.index_select(0, index), width));
    }
  }
  result.features = net_->WithSpeechFace(decoded, batch.frame_features, batch.speaker);
  SyncDevice(device);
  result.timings.decode_seconds = SecondsSince(start);
  return result;
}

}  // namespace persona::model
