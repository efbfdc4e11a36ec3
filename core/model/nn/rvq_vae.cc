#include "core/model/nn/rvq_vae.h"

#include <cmath>

namespace persona::model::nn {
namespace {

namespace F = torch::nn::functional;
using torch::indexing::Slice;

torch::nn::Conv1d Conv(int64_t in, int64_t out, int64_t kernel, int64_t stride = 1,
                       int64_t padding = 0, int64_t dilation = 1) {
  return torch::nn::Conv1d(
      torch::nn::Conv1dOptions(in, out, kernel).stride(stride).padding(padding).dilation(dilation));
}

// Channel-last <-> channel-first for the conv stacks.
torch::Tensor ToChannels(const torch::Tensor& x) { return x.transpose(1, 2); }

// Residual blocks with dilations growth^(depth-1), ..., growth, 1 (MoMask
// reverses the order in both encoder and decoder).
void AppendResnet(torch::nn::Sequential& net, const RvqConfig& config) {
  std::vector<int64_t> dilations;
  int64_t dilation = 1;
  for (int i = 0; i < config.depth; ++i) {
    dilations.push_back(dilation);
    dilation *= config.dilation_growth;
  }
  for (auto it = dilations.rbegin(); it != dilations.rend(); ++it) {
    net->push_back(ResConvBlock(config.width, *it, config.dropout));
  }
}

// Gumbel(0, 1) noise shaped like `like`.
torch::Tensor GumbelNoise(const torch::Tensor& like) {
  auto uniform = torch::rand_like(like).clamp(1e-10, 1.0 - 1e-10);
  return -torch::log(-torch::log(uniform));
}

// Repeats x (N, C) until it has at least `count` rows, with small noise
// when it had to repeat (MoMask's _tile), then takes a random subset.
torch::Tensor TileRows(const torch::Tensor& x, int64_t count) {
  torch::Tensor rows = x;
  if (x.size(0) < count) {
    const int64_t repeats = (count + x.size(0) - 1) / x.size(0);
    rows = x.repeat({repeats, 1});
    rows = rows + torch::randn_like(rows) * (0.01 / std::sqrt(static_cast<double>(x.size(1))));
  }
  auto order = torch::randperm(rows.size(0), torch::TensorOptions().device(x.device()));
  return rows.index_select(0, order.narrow(0, 0, count));
}

torch::Tensor SnakeBeta(const torch::Tensor& x, const torch::Tensor& log_alpha,
                        const torch::Tensor& log_beta) {
  // x + 1/beta * sin^2(alpha x), log-scale parameters as in BigVGAN.
  auto alpha = torch::exp(log_alpha).view({1, -1, 1});
  auto beta = torch::exp(log_beta).view({1, -1, 1});
  return x + torch::pow(torch::sin(x * alpha), 2) / (beta + 1e-9);
}

// Weight-normalised conv: w = g * v / ||v|| (norm over all but dim 0).
torch::Tensor WeightNormConv(const torch::Tensor& x, const torch::Tensor& v, const torch::Tensor& g,
                             const torch::Tensor& bias, int64_t dilation) {
  auto norm = v.flatten(1).norm(2, 1).view({-1, 1, 1});
  auto weight = v * (g.view({-1, 1, 1}) / (norm + 1e-12));
  const int64_t padding = dilation * (v.size(2) - 1) / 2;
  return F::conv1d(x, weight, F::Conv1dFuncOptions().bias(bias).padding(padding).dilation(dilation));
}

}  // namespace

const char* PartKey(int part) {
  static const char* const kKeys[kNumParts] = {"upper", "hands", "lower", "face"};
  return kKeys[part];
}

// ---------------------------------------------------------------- conv stacks

ResConvBlockImpl::ResConvBlockImpl(int64_t width, int64_t dilation, double dropout) {
  conv_dilated_ = register_module("conv_dilated", Conv(width, width, 3, 1, dilation, dilation));
  conv_pointwise_ = register_module("conv_pointwise", Conv(width, width, 1));
  dropout_ = register_module("dropout", torch::nn::Dropout(dropout));
}

torch::Tensor ResConvBlockImpl::forward(const torch::Tensor& x) {
  return x + dropout_(conv_pointwise_(torch::relu(conv_dilated_(torch::relu(x)))));
}

MotionEncoderImpl::MotionEncoderImpl(int64_t in_dim, const RvqConfig& config) {
  net_ = torch::nn::Sequential();
  net_->push_back(Conv(in_dim, config.width, 3, 1, 1));
  net_->push_back(torch::nn::ReLU());
  for (int i = 0; i < config.down_t; ++i) {
    net_->push_back(Conv(config.width, config.width, 4, 2, 1));
    AppendResnet(net_, config);
  }
  net_->push_back(Conv(config.width, config.code_dim, 3, 1, 1));
  register_module("net", net_);
}

torch::Tensor MotionEncoderImpl::forward(const torch::Tensor& motion) {
  return ToChannels(net_->forward(ToChannels(motion)));
}

MotionDecoderImpl::MotionDecoderImpl(int64_t out_dim, const RvqConfig& config) {
  net_ = torch::nn::Sequential();
  net_->push_back(Conv(config.code_dim, config.width, 3, 1, 1));
  net_->push_back(torch::nn::ReLU());
  for (int i = 0; i < config.down_t; ++i) {
    AppendResnet(net_, config);
    auto upsample = torch::nn::UpsampleOptions().scale_factor(std::vector<double>{2.0});
    if (config.upsample == "linear") {
      upsample.mode(torch::kLinear).align_corners(false);
    } else {
      upsample.mode(torch::kNearest);
    }
    net_->push_back(torch::nn::Upsample(upsample));
    net_->push_back(Conv(config.width, config.width, 3, 1, 1));
  }
  net_->push_back(Conv(config.width, config.width, 3, 1, 1));
  net_->push_back(torch::nn::ReLU());
  net_->push_back(Conv(config.width, out_dim, 3, 1, 1));
  register_module("net", net_);
}

torch::Tensor MotionDecoderImpl::forward(const torch::Tensor& latent) {
  return ToChannels(net_->forward(ToChannels(latent)));
}

// ------------------------------------------------------------------ quantizer

QuantizerImpl::QuantizerImpl(int64_t num_codes, int64_t dim, double decay)
    : num_codes_(num_codes), decay_(decay) {
  codebook = register_buffer("codebook", torch::randn({num_codes, dim}) * 0.02);
  code_sum = register_buffer("code_sum", codebook.clone());
  code_count = register_buffer("code_count", torch::ones({num_codes}));
  initialized = register_buffer("initialized", torch::zeros({}));
}

torch::Tensor QuantizerImpl::SelectCodes(const torch::Tensor& x, const torch::Tensor& allowed,
                                         const torch::Tensor& gumbel_tau) {
  auto cb = codebook.to(x.dtype());
  // ||x||^2 - 2 x.c + ||c||^2
  auto distance = x.pow(2).sum(1, true) - 2 * torch::matmul(x, cb.t()) + cb.pow(2).sum(1).unsqueeze(0);
  if (gumbel_tau.defined()) {
    auto score = -distance / gumbel_tau.unsqueeze(1) + GumbelNoise(distance);
    if (allowed.defined()) score = score.masked_fill(allowed.logical_not(), -INFINITY);
    return score.argmax(1);
  }
  if (allowed.defined()) distance = distance.masked_fill(allowed.logical_not(), INFINITY);
  return distance.argmin(1);
}

torch::Tensor QuantizerImpl::Lookup(const torch::Tensor& indices) const {
  auto valid = indices.ge(0);
  auto rows = codebook.index_select(0, indices.clamp_min(0).flatten());
  auto shape = indices.sizes().vec();
  shape.push_back(codebook.size(1));
  return rows.view(shape) * valid.unsqueeze(-1).to(rows.dtype());
}

void QuantizerImpl::UpdateEma(const torch::Tensor& x, const torch::Tensor& indices) {
  torch::NoGradGuard no_grad;
  auto flat = x.detach().to(torch::kFloat32);
  if (initialized.item<float>() == 0.0f) {
    codebook.copy_(TileRows(flat, num_codes_));
    code_sum.copy_(codebook);
    code_count.fill_(1.0);
    initialized.fill_(1.0);
    return;
  }
  auto onehot = torch::zeros({num_codes_, flat.size(0)}, flat.options());
  onehot.scatter_(0, indices.unsqueeze(0), 1.0);
  auto batch_sum = torch::matmul(onehot, flat);
  auto batch_count = onehot.sum(1);
  code_sum.mul_(decay_).add_(batch_sum, 1.0 - decay_);
  code_count.mul_(decay_).add_(batch_count, 1.0 - decay_);
  // Dead codes (EMA count below one) restart from random batch vectors.
  auto used = code_count.ge(1.0).unsqueeze(1).to(flat.dtype());
  auto replacement = TileRows(flat, num_codes_);
  codebook.copy_(used * code_sum / code_count.clamp_min(1e-6).unsqueeze(1) + (1 - used) * replacement);
}

double QuantizerImpl::Perplexity(const torch::Tensor& indices) const {
  auto valid = indices.flatten();
  valid = valid.index({valid.ge(0)});
  if (valid.numel() == 0) return 0.0;
  auto counts = torch::bincount(valid, {}, num_codes_).to(torch::kFloat32);
  auto p = counts / counts.sum();
  return std::exp(-(p * torch::log(p + 1e-7)).sum().item<double>());
}

// ----------------------------------------------------------- speech and text

ConvSpeechEncoderImpl::ConvSpeechEncoderImpl(int64_t feature_dims, int64_t hidden,
                                             int64_t code_dim, int64_t down_t, double dropout) {
  input_norm_ = register_module("input_norm",
                                torch::nn::LayerNorm(torch::nn::LayerNormOptions({feature_dims})));
  net_ = torch::nn::Sequential();
  dropout_ = dropout;
  net_->push_back(Conv(feature_dims, hidden, 3, 1, 1));
  net_->push_back(torch::nn::GELU());
  for (int64_t i = 0; i < down_t; ++i) {
    net_->push_back(Conv(hidden, hidden, 4, 2, 1));
    net_->push_back(torch::nn::GELU());
    net_->push_back(Conv(hidden, hidden, 3, 1, 1));
    net_->push_back(torch::nn::GELU());
  }
  net_->push_back(Conv(hidden, code_dim, 3, 1, 1));
  register_module("net", net_);
}

torch::Tensor ConvSpeechEncoderImpl::forward(const torch::Tensor& frame_features) {
  auto features = ToChannels(net_->forward(ToChannels(input_norm_(frame_features))));
  return dropout_ > 0 ? torch::dropout(features, dropout_, is_training()) : features;
}

TextEmbeddingImpl::TextEmbeddingImpl(int64_t num_buckets, int64_t dim, int64_t downsample)
    : downsample_(downsample) {
  embedding_ = register_module(
      "embedding", torch::nn::Embedding(torch::nn::EmbeddingOptions(num_buckets + 1, dim).padding_idx(0)));
}

torch::Tensor TextEmbeddingImpl::forward(const torch::Tensor& word_ids) {
  auto embedded = embedding_(word_ids);  // (B, W, D)
  const int64_t batch = embedded.size(0), tokens = embedded.size(1) / downsample_;
  return embedded.view({batch, tokens, downsample_, -1}).mean(2);
}

SemanticPredictorImpl::SemanticPredictorImpl(int64_t dim, int64_t num_classes) {
  conv_ = register_module("conv", Conv(2 * dim, dim, 3, 1, 1));
  out_ = register_module("out", Conv(dim, num_classes, 1));
}

torch::Tensor SemanticPredictorImpl::forward(const torch::Tensor& speech, const torch::Tensor& text) {
  auto x = ToChannels(torch::cat({speech, text}, -1));
  return ToChannels(out_(torch::gelu(conv_(x))));
}

// ----------------------------------------------------------------- MSAF, CPA

MsafImpl::MsafImpl(int64_t dim, int64_t num_heads) {
  prosody_ = torch::nn::Sequential(torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})),
                                   torch::nn::Linear(dim, dim), torch::nn::GELU(),
                                   torch::nn::Linear(dim, dim));
  register_module("prosody", prosody_);
  fuse_ = torch::nn::Sequential(torch::nn::Linear(dim, dim), torch::nn::GELU(),
                                torch::nn::Linear(dim, dim));
  register_module("fuse", fuse_);
  scale_embedding_ = register_parameter("scale_embedding", torch::randn({3, dim}) * 0.02);
  hands_query_ = register_module("hands_query", torch::nn::Linear(dim, dim));
  global_query_ = register_parameter("global_query", torch::randn({1, 1, dim}) * 0.02);
  global_attention_ = register_module("global_attention", MultiHeadAttention(dim, num_heads));
  query_norms_ = register_module("query_norms", torch::nn::ModuleList());
  cross_attention_ = register_module("cross_attention", torch::nn::ModuleList());
  gates_ = register_module("gates", torch::nn::ModuleList());
  torch::NoGradGuard no_grad;
  for (int part = 0; part < kNumParts; ++part) {
    query_norms_->push_back(torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})));
    cross_attention_->push_back(MultiHeadAttention(dim, num_heads));
    auto gate = torch::nn::Linear(dim, 1);
    // Scalar gates start closed (sigmoid(-2) = 0.12, sigmoid(-3) = 0.05) so
    // audio enters gradually (Appendix B.1).
    gate->weight.zero_();
    gate->bias.fill_(part == kHandsPart ? -2.0 : -3.0);
    gates_->push_back(gate);
  }
}

std::vector<torch::Tensor> MsafImpl::forward(const std::vector<torch::Tensor>& content,
                                             const torch::Tensor& speech) {
  const int64_t batch = speech.size(0), tokens = speech.size(1), dim = speech.size(2);
  // Multi-scale audio tokens: prosody at 1x, 2x and 4x, concatenated in time.
  auto base = prosody_->forward(speech);
  std::vector<torch::Tensor> scales;
  for (int64_t s = 0; s < 3; ++s) {
    const int64_t factor = int64_t{1} << s;
    auto pooled = factor == 1 ? base
                              : ToChannels(F::avg_pool1d(ToChannels(base), F::AvgPool1dFuncOptions(factor)
                                                                               .stride(factor)
                                                                               .ceil_mode(true)));
    scales.push_back(pooled + scale_embedding_[s]);
  }
  auto audio = fuse_->forward(torch::cat(scales, 1));  // (B, ~1.75 T', D)

  // Q_learn attends over the stacked part features at each time step.
  auto stacked = torch::stack(content, 2).reshape({batch * tokens, kNumParts, dim});
  auto global = global_attention_(global_query_.expand({batch * tokens, 1, dim}), stacked, stacked)
                    .view({batch, tokens, dim});

  std::vector<torch::Tensor> fused;
  for (int part = 0; part < kNumParts; ++part) {
    torch::Tensor query;
    if (part == kHandsPart) {
      // Hands query from their latent velocity (first step repeats).
      auto previous = torch::cat({content[part].narrow(1, 0, 1), content[part].narrow(1, 0, tokens - 1)}, 1);
      query = hands_query_(content[part] - previous);
    } else {
      query = query_norms_[part]->as<torch::nn::LayerNorm>()->forward(content[part] + global);
    }
    auto attended = cross_attention_[part]->as<MultiHeadAttention>()->forward(query, audio, audio);
    auto gate = torch::sigmoid(gates_[part]->as<torch::nn::Linear>()->forward(attended));
    fused.push_back(content[part] + gate * attended);
  }
  return fused;
}

CpaImpl::CpaImpl(int64_t dim, int64_t num_heads, int64_t num_layers) {
  part_embedding_ = register_parameter("part_embedding", torch::randn({kNumParts, dim}) * 0.02);
  layers_ = register_module("layers", torch::nn::ModuleList());
  for (int64_t i = 0; i < num_layers; ++i) layers_->push_back(TransformerLayer(dim, num_heads, 2 * dim, 0.0));
}

std::vector<torch::Tensor> CpaImpl::forward(const std::vector<torch::Tensor>& content) {
  const int64_t batch = content[0].size(0), tokens = content[0].size(1), dim = content[0].size(2);
  auto x = torch::stack(content, 2).reshape({batch * tokens, kNumParts, dim}) + part_embedding_;
  for (const auto& layer : *layers_) x = layer->as<TransformerLayer>()->forward(x);
  auto parts = x.view({batch, tokens, kNumParts, dim}).unbind(2);
  return std::vector<torch::Tensor>(parts.begin(), parts.end());
}

// ---------------------------------------------------------- phoneme predictor

PhonemePredictorImpl::PhonemePredictorImpl(int64_t dim, int64_t hidden, int64_t num_classes) {
  input_ = register_module("input", Conv(dim, hidden, 1));
  for (int unit = 0; unit < 3; ++unit) {
    std::array<torch::Tensor, 6> conv;
    const std::string prefix = "unit" + std::to_string(unit) + "_";
    auto v1 = torch::randn({hidden, hidden, 3}) / std::sqrt(3.0 * hidden);
    auto v2 = torch::randn({hidden, hidden, 1}) / std::sqrt(1.0 * hidden);
    conv[0] = register_parameter(prefix + "conv1_v", v1);
    // register_parameter made v1/v2 require grad: detach the norms so the
    // gains are leaf tensors an optimizer accepts.
    conv[1] = register_parameter(prefix + "conv1_g", v1.flatten(1).norm(2, 1).detach());
    conv[2] = register_parameter(prefix + "conv1_bias", torch::zeros({hidden}));
    conv[3] = register_parameter(prefix + "conv2_v", v2);
    conv[4] = register_parameter(prefix + "conv2_g", v2.flatten(1).norm(2, 1).detach());
    conv[5] = register_parameter(prefix + "conv2_bias", torch::zeros({hidden}));
    units_.push_back(conv);
    std::array<torch::Tensor, 4> snake;
    snake[0] = register_parameter(prefix + "snake1_log_alpha", torch::zeros({hidden}));
    snake[1] = register_parameter(prefix + "snake1_log_beta", torch::zeros({hidden}));
    snake[2] = register_parameter(prefix + "snake2_log_alpha", torch::zeros({hidden}));
    snake[3] = register_parameter(prefix + "snake2_log_beta", torch::zeros({hidden}));
    snakes_.push_back(snake);
  }
  final_alpha_ = register_parameter("final_snake_log_alpha", torch::zeros({hidden}));
  final_beta_ = register_parameter("final_snake_log_beta", torch::zeros({hidden}));
  head_ = register_module("head", torch::nn::Linear(hidden, num_classes));
}

torch::Tensor PhonemePredictorImpl::forward(const torch::Tensor& content) {
  auto x = input_(ToChannels(content));
  for (size_t unit = 0; unit < units_.size(); ++unit) {
    const auto& c = units_[unit];
    const auto& s = snakes_[unit];
    const int64_t dilation = static_cast<int64_t>(unit) + 1;  // 1, 2, 3
    auto y = WeightNormConv(SnakeBeta(x, s[0], s[1]), c[0], c[1], c[2], dilation);
    y = WeightNormConv(SnakeBeta(y, s[2], s[3]), c[3], c[4], c[5], 1);
    x = x + y;
  }
  return head_(ToChannels(SnakeBeta(x, final_alpha_, final_beta_)));
}

// -------------------------------------------------------------------- RVQ-VAE

RvqVaeImpl::RvqVaeImpl(const ModelConfig& config, const std::vector<int64_t>& part_dims,
                       int64_t audio_feature_dims)
    : config_(config) {
  const RvqConfig& rvq = config.rvq;
  for (int part = 0; part < kNumParts; ++part) {
    const std::string key = PartKey(part);
    encoders_.push_back(register_module(key + "_encoder", MotionEncoder(part_dims[part], rvq)));
    decoders_.push_back(register_module(key + "_decoder", MotionDecoder(part_dims[part], rvq)));
    // Face is a plain VQ: content only (paper section 3.1).
    const int layers = part == kFacePart ? 1 : rvq.num_quantizers;
    std::vector<Quantizer> stack;
    for (int layer = 0; layer < layers; ++layer) {
      stack.push_back(register_module(key + "_quantizer" + std::to_string(layer),
                                      Quantizer(rvq.num_codes, rvq.code_dim, rvq.ema_decay)));
    }
    quantizers_.push_back(stack);
  }
  if (config.speech.kind == "whisper_base") {
    whisper_speech_ = register_module("speech_whisper", WhisperSpeechEncoder(config.speech, rvq.code_dim));
  } else {
    conv_speech_ = register_module(
        "speech", ConvSpeechEncoder(audio_feature_dims, config.speech.hidden, rvq.code_dim, rvq.down_t));
  }
  text_ = register_module("text", TextEmbedding(config.text_buckets, rvq.code_dim, config.downsample_factor()));
  semantic_ = register_module("semantic", SemanticPredictor(rvq.code_dim, rvq.num_semantic_classes));
  msaf_ = register_module("msaf", Msaf(rvq.code_dim, rvq.msaf_heads));
  cpa_ = register_module("cpa", Cpa(rvq.code_dim, rvq.cpa_heads, rvq.cpa_layers));
  phonemes_ = register_module("phonemes", PhonemePredictor(rvq.code_dim, rvq.phoneme_hidden, rvq.num_phonemes));
}

torch::Tensor RvqVaeImpl::EncodeSpeech(const torch::Tensor& frame_features, const torch::Tensor& mel) {
  if (whisper_speech_) return whisper_speech_(mel, frame_features.size(1) / config_.downsample_factor());
  return conv_speech_(frame_features);
}

torch::Tensor RvqVaeImpl::EncodeText(const torch::Tensor& word_ids, int64_t batch, int64_t tokens) {
  if (!word_ids.defined()) {
    auto options = torch::TensorOptions().device(semantic_->parameters()[0].device())
                       .dtype(semantic_->parameters()[0].dtype());
    return torch::zeros({batch, tokens, config_.rvq.code_dim}, options);
  }
  return text_(word_ids);
}

torch::Tensor RvqVaeImpl::SemanticLogits(const torch::Tensor& speech, const torch::Tensor& text) {
  return semantic_(speech, text);
}

torch::Tensor RvqVaeImpl::RegionMask(const torch::Tensor& semantic_logits) const {
  const RvqConfig& rvq = config_.rvq;
  auto top = std::get<1>(semantic_logits.topk(rvq.active_regions, -1));  // (N, k)
  auto region_active = torch::zeros({semantic_logits.size(0), rvq.num_semantic_regions},
                                    torch::TensorOptions().dtype(torch::kBool).device(semantic_logits.device()));
  region_active.scatter_(1, top, true);
  // Code m belongs to region m / region_size; codes past K * region_size to none.
  auto code_region = torch::div(
      torch::arange(rvq.num_codes, torch::TensorOptions().dtype(torch::kLong).device(semantic_logits.device())),
      rvq.region_size(), "floor");
  auto in_any_region = code_region.lt(rvq.num_semantic_regions);
  auto gathered = region_active.index_select(1, code_region.clamp_max(rvq.num_semantic_regions - 1));
  return gathered.logical_and(in_any_region.unsqueeze(0));
}

RvqForward RvqVaeImpl::forward(const std::vector<torch::Tensor>& parts,
                               const torch::Tensor& frame_features, const torch::Tensor& mel,
                               const torch::Tensor& word_ids, const torch::Tensor& intensity) {
  const RvqConfig& rvq = config_.rvq;
  RvqForward out;
  out.speech = EncodeSpeech(frame_features, mel);
  const int64_t batch = out.speech.size(0), tokens = out.speech.size(1);
  out.semantic_logits = SemanticLogits(out.speech, EncodeText(word_ids, batch, tokens));
  // Routing follows psi's prediction; psi learns from its own loss, not
  // through the (non-differentiable) code choice.
  auto allowed = RegionMask(out.semantic_logits.detach().reshape({batch * tokens, -1}));

  torch::Tensor tau;
  if (is_training()) {
    auto eta = intensity.defined() ? intensity.reshape({-1}).to(out.speech.dtype())
                                   : torch::zeros({batch * tokens}, out.speech.options());
    tau = rvq.gumbel_tau0 * torch::exp(-rvq.kappa * eta);
  }
  // Quantize dropout: keep layers 0..last (inclusive) for the whole batch.
  int last_layer = rvq.num_quantizers - 1;
  if (is_training() && torch::rand({1}).item<double>() < rvq.quantize_dropout_prob) {
    last_layer = static_cast<int>(torch::randint(0, rvq.num_quantizers, {1}).item<int64_t>());
  }

  out.commit_loss = torch::zeros({}, out.speech.options());
  std::vector<torch::Tensor> content_latents;
  for (int part = 0; part < kNumParts; ++part) {
    auto z = encoders_[part](parts[part]);  // (B, T', D)
    out.latents.push_back(z);
    auto flat = z.reshape({batch * tokens, -1});
    auto residual = flat;
    auto style = torch::zeros_like(flat);
    torch::Tensor content;
    std::vector<torch::Tensor> layer_indices;
    double layer_commit_count = 0;
    auto part_commit = torch::zeros({}, flat.options());
    for (int layer = 0; layer < num_layers(part); ++layer) {
      if (layer > last_layer && part != kFacePart) {
        layer_indices.push_back(torch::full({batch * tokens}, -1, torch::TensorOptions().dtype(torch::kLong).device(flat.device())));
        continue;
      }
      Quantizer& quantizer = quantizers_[part][layer];
      // SMoC on the content layer of the body parts; style layers and the
      // face search their whole codebook.
      const bool routed = layer == 0 && part != kFacePart;
      auto indices = quantizer->SelectCodes(residual.detach(), routed ? allowed : torch::Tensor(),
                                            is_training() ? (layer == 0 ? tau : torch::full_like(tau, rvq.gumbel_tau0))
                                                          : torch::Tensor());
      if (is_training()) quantizer->UpdateEma(residual, indices);
      auto quantized = quantizer->Lookup(indices).to(flat.dtype());
      part_commit = part_commit + F::mse_loss(residual, quantized.detach());
      layer_commit_count += 1;
      // Straight-through estimator.
      auto straight = residual + (quantized - residual).detach();
      if (layer == 0) {
        content = straight;
        out.style_residual.push_back((flat - quantized.detach()).view({batch, tokens, -1}));
      } else {
        style = style + straight;
      }
      residual = residual - quantized.detach();
      layer_indices.push_back(indices);
      if (layer == 0) out.perplexity.push_back(quantizer->Perplexity(indices));
    }
    out.commit_loss = out.commit_loss + part_commit / layer_commit_count;
    out.indices.push_back(torch::stack(layer_indices, 1).view({batch, tokens, -1}));
    content_latents.push_back(content.view({batch, tokens, -1}));
    out.style.push_back(style.view({batch, tokens, -1}));
  }
  out.content = content_latents;
  out.reconstruction = Decode(content_latents, out.style, out.speech);
  return out;
}

std::vector<torch::Tensor> RvqVaeImpl::Tokenize(const std::vector<torch::Tensor>& parts,
                                                const torch::Tensor& semantic_logits) {
  std::vector<torch::Tensor> result;
  for (int part = 0; part < kNumParts; ++part) {
    auto z = encoders_[part](parts[part]);
    const int64_t batch = z.size(0), tokens = z.size(1);
    auto residual = z.reshape({batch * tokens, -1});
    torch::Tensor allowed;
    if (semantic_logits.defined() && part != kFacePart) {
      allowed = RegionMask(semantic_logits.reshape({batch * tokens, -1}));
    }
    std::vector<torch::Tensor> layer_indices;
    for (int layer = 0; layer < num_layers(part); ++layer) {
      auto indices = quantizers_[part][layer]->SelectCodes(residual, layer == 0 ? allowed : torch::Tensor());
      residual = residual - quantizers_[part][layer]->Lookup(indices).to(residual.dtype());
      layer_indices.push_back(indices);
    }
    result.push_back(torch::stack(layer_indices, 1).view({batch, tokens, -1}));
  }
  return result;
}

torch::Tensor RvqVaeImpl::ContentLatent(int part, const torch::Tensor& content_indices) const {
  return quantizers_[part][0]->Lookup(content_indices);
}

torch::Tensor RvqVaeImpl::StyleLatent(int part, const torch::Tensor& style_indices) const {
  // style_indices (B, T', layers - 1); sum of the style codebooks' rows.
  const int layers = num_layers(part);
  torch::Tensor sum;
  for (int layer = 1; layer < layers && layer - 1 < style_indices.size(-1); ++layer) {
    auto rows = quantizers_[part][layer]->Lookup(style_indices.select(-1, layer - 1));
    sum = sum.defined() ? sum + rows : rows;
  }
  if (!sum.defined()) {
    auto shape = style_indices.sizes().vec();
    shape.back() = config_.rvq.code_dim;
    sum = torch::zeros(shape, quantizers_[part][0]->codebook.options());
  }
  return sum;
}

std::vector<torch::Tensor> RvqVaeImpl::Decode(const std::vector<torch::Tensor>& content,
                                              const std::vector<torch::Tensor>& style,
                                              const torch::Tensor& speech) {
  auto fused = cpa_(msaf_(content, speech));
  std::vector<torch::Tensor> motion;
  for (int part = 0; part < kNumParts; ++part) {
    motion.push_back(decoders_[part](fused[part] + style[part]));
  }
  return motion;
}

}  // namespace persona::model::nn
