#include "core/model/nn/generators.h"

namespace persona::model::nn {

using torch::indexing::Slice;

ContentMaskedTransformerImpl::ContentMaskedTransformerImpl(const TransformerConfig& config,
                                                           int64_t num_codes, int64_t speech_dim,
                                                           int64_t num_speakers, int64_t tokens)
    : num_codes_(num_codes) {
  const int64_t d = config.latent_dim;
  token_embedding_ = register_module("token_embedding", torch::nn::Embedding(num_codes + 1, d));
  speaker_embedding_ = register_module("speaker_embedding", torch::nn::Embedding(num_speakers, d));
  segment_embedding_ = register_module("segment_embedding", torch::nn::Embedding(3, d));
  speech_projection_ = register_module("speech_projection", torch::nn::Linear(speech_dim, d));
  null_speaker_ = register_parameter("null_speaker", torch::zeros({d}));
  null_speech_ = register_parameter("null_speech", torch::zeros({d}));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  transformer_ = register_module(
      "transformer", TransformerStack(config.num_layers, d, config.num_heads, config.ff_dim, config.dropout));
  head_ = register_module("head", ClassifierHead(d, num_codes));
  InitTransformerWeights(*this);
  positions_ = SinusoidalPositions(tokens, d);
}

torch::Tensor ContentMaskedTransformerImpl::forward(const torch::Tensor& tokens,
                                                    const torch::Tensor& speech,
                                                    const torch::Tensor& speaker,
                                                    const torch::Tensor& use_condition) {
  const int64_t length = tokens.size(1);
  auto positions = positions_.narrow(0, 0, length).to(speech_projection_->weight.options());
  auto condition = use_condition.view({-1, 1, 1}).to(positions.dtype());
  auto speaker_token = condition * speaker_embedding_(speaker).unsqueeze(1) +
                       (1 - condition) * null_speaker_.view({1, 1, -1});
  auto speech_tokens = condition * speech_projection_(speech.to(positions.dtype())) +
                       (1 - condition) * null_speech_.view({1, 1, -1});
  const auto& segments = segment_embedding_->weight;
  auto sequence = torch::cat({speaker_token + segments[0],
                              speech_tokens + positions + segments[1],
                              token_embedding_(tokens) + positions + segments[2]},
                             1);
  auto hidden = transformer_(dropout_(sequence));
  return head_(hidden.narrow(1, 1 + length, length));
}

StyleResidualTransformerImpl::StyleResidualTransformerImpl(const TransformerConfig& config,
                                                           int64_t num_codes,
                                                           int64_t num_style_layers, int64_t tokens)
    : num_style_layers_(num_style_layers) {
  const int64_t d = config.latent_dim;
  content_embedding_ = register_module("content_embedding", torch::nn::Embedding(num_codes, d));
  layer_embedding_ = register_module("layer_embedding", torch::nn::Embedding(num_style_layers, d));
  style_embedding_ =
      register_parameter("style_embedding", torch::randn({num_style_layers, num_codes, d}) * 0.02);
  output_bias_ = register_parameter("output_bias", torch::zeros({num_style_layers, num_codes}));
  style_query_ = register_parameter("style_query", torch::randn({1, 1, d}) * 0.02);
  null_style_ = register_parameter("null_style", torch::zeros({d}));
  style_attention_ = register_module("style_attention", MultiHeadAttention(d, config.num_heads));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  transformer_ = register_module(
      "transformer", TransformerStack(config.num_layers, d, config.num_heads, config.ff_dim, config.dropout));
  head_ = register_module("head", ClassifierHead(d, 0));
  InitTransformerWeights(*this);
  positions_ = SinusoidalPositions(4096, d);
}

torch::Tensor StyleResidualTransformerImpl::GlobalStyle(const torch::Tensor& reference_tokens,
                                                        const torch::Tensor& reference_padding) {
  const int64_t batch = reference_tokens.size(0), length = reference_tokens.size(1);
  // Embed each layer's reference ids with that layer's table and sum.
  torch::Tensor embedded;
  for (int64_t layer = 0; layer < num_style_layers_; ++layer) {
    auto ids = reference_tokens.select(2, layer);
    auto rows = torch::embedding(style_embedding_[layer], ids.clamp_min(0)) *
                ids.ge(0).unsqueeze(-1).to(style_embedding_.dtype());
    embedded = embedded.defined() ? embedded + rows : rows;
  }
  embedded = embedded + positions_.narrow(0, 0, length).to(embedded.options());
  auto query = style_query_.expand({batch, 1, style_query_.size(2)});
  return style_attention_(query, embedded, embedded, reference_padding).squeeze(1);
}

torch::Tensor StyleResidualTransformerImpl::InputEmbedding(const torch::Tensor& content,
                                                           const torch::Tensor& style, int64_t layer) {
  auto history = content_embedding_(content);
  for (int64_t l = 0; l < layer; ++l) history = AddLayer(history, style.select(2, l), l);
  return history;
}

torch::Tensor StyleResidualTransformerImpl::AddLayer(const torch::Tensor& history,
                                                     const torch::Tensor& ids, int64_t layer) {
  return history + torch::embedding(style_embedding_[layer], ids);
}

torch::Tensor StyleResidualTransformerImpl::forward(const torch::Tensor& input_embedding,
                                                    const torch::Tensor& layer,
                                                    const torch::Tensor& global_style,
                                                    const torch::Tensor& use_condition) {
  const int64_t length = input_embedding.size(1);
  auto style = global_style.to(null_style_.dtype());
  auto condition = use_condition.view({-1, 1}).to(style.dtype());
  auto style_token = condition * style + (1 - condition) * null_style_.unsqueeze(0);
  auto sequence = torch::cat({style_token.unsqueeze(1), layer_embedding_(layer).unsqueeze(1),
                              input_embedding + positions_.narrow(0, 0, length).to(input_embedding.options())},
                             1);
  auto hidden = head_->Hidden(transformer_(dropout_(sequence)).narrow(1, 2, length));
  // Tied projection: logits = h . E_layer^T + b_layer, per sample.
  auto weights = style_embedding_.index_select(0, layer);  // (B, codes, d)
  auto bias = output_bias_.index_select(0, layer).unsqueeze(1);
  return BatchedMatmul(hidden, weights, /*transpose_b=*/true) + bias;
}

}  // namespace persona::model::nn
