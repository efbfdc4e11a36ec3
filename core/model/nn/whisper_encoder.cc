#include "core/model/nn/whisper_encoder.h"

#include <cmath>

#include "core/model/nn/layers.h"

namespace persona::model::nn {

WhisperBlockImpl::WhisperBlockImpl(int64_t state, int64_t heads) : heads_(heads) {
  attn_ln_ = register_module("attn_ln", torch::nn::LayerNorm(torch::nn::LayerNormOptions({state})));
  // Whisper's key projection has no bias.
  query_ = register_module("attn_query", torch::nn::Linear(state, state));
  key_ = register_module("attn_key", torch::nn::Linear(torch::nn::LinearOptions(state, state).bias(false)));
  value_ = register_module("attn_value", torch::nn::Linear(state, state));
  out_ = register_module("attn_out", torch::nn::Linear(state, state));
  mlp_ln_ = register_module("mlp_ln", torch::nn::LayerNorm(torch::nn::LayerNormOptions({state})));
  mlp_in_ = register_module("mlp_0", torch::nn::Linear(state, 4 * state));
  mlp_out_ = register_module("mlp_2", torch::nn::Linear(4 * state, state));
}

torch::Tensor WhisperBlockImpl::forward(const torch::Tensor& x) {
  const int64_t batch = x.size(0), length = x.size(1), state = x.size(2);
  auto split = [&](const torch::Tensor& t) {
    return t.view({batch, length, heads_, state / heads_}).transpose(1, 2);
  };
  auto h = attn_ln_(x);
  auto attended = Attention(split(query_(h)), split(key_(h)), split(value_(h)), {});
  auto y = x + out_(attended.transpose(1, 2).reshape({batch, length, state}));
  return y + mlp_out_(torch::gelu(mlp_in_(mlp_ln_(y))));
}

WhisperAudioEncoderImpl::WhisperAudioEncoderImpl(const SpeechEncoderConfig& config) {
  const int64_t state = config.whisper_state;
  conv1_ = register_module("conv1", torch::nn::Conv1d(torch::nn::Conv1dOptions(80, state, 3).padding(1)));
  conv2_ = register_module(
      "conv2", torch::nn::Conv1d(torch::nn::Conv1dOptions(state, state, 3).stride(2).padding(1)));
  // Whisper stores its sinusoidal table as a buffer; keep it in the
  // checkpoint so converted weights round-trip unchanged.
  positional_embedding_ = register_buffer(
      "positional_embedding", SinusoidalPositions(config.whisper_max_positions, state));
  blocks_ = register_module("blocks", torch::nn::ModuleList());
  for (int i = 0; i < config.whisper_layers; ++i) {
    blocks_->push_back(WhisperBlock(state, config.whisper_heads));
  }
  ln_post_ = register_module("ln_post", torch::nn::LayerNorm(torch::nn::LayerNormOptions({state})));
}

torch::Tensor WhisperAudioEncoderImpl::forward(const torch::Tensor& mel) {
  auto x = torch::gelu(conv1_(mel.transpose(1, 2)));
  x = torch::gelu(conv2_(x)).transpose(1, 2);  // (B, L, state)
  const int64_t length = std::min<int64_t>(x.size(1), positional_embedding_.size(0));
  x = x.narrow(1, 0, length) + positional_embedding_.narrow(0, 0, length).to(x.dtype());
  for (const auto& block : *blocks_) x = block->as<WhisperBlock>()->forward(x);
  return ln_post_(x);
}

WhisperSpeechEncoderImpl::WhisperSpeechEncoderImpl(const SpeechEncoderConfig& config,
                                                   int64_t code_dim) {
  encoder_ = register_module("encoder", WhisperAudioEncoder(config));
  projection_ = register_module("projection", torch::nn::Linear(config.whisper_state, code_dim));
  for (auto& parameter : encoder_->parameters()) parameter.set_requires_grad(false);
}

torch::Tensor WhisperSpeechEncoderImpl::forward(const torch::Tensor& mel, int64_t tokens) {
  torch::Tensor features;
  {
    // The encoder is frozen (paper): no graph through it even in training.
    torch::NoGradGuard no_grad;
    features = encoder_(mel);  // (B, L, state) at 50 Hz
  }
  // 50 Hz -> token rate (7.5 Hz): average over equal spans.
  auto pooled = torch::adaptive_avg_pool1d(features.transpose(1, 2), tokens).transpose(1, 2);
  return projection_(pooled);
}

}  // namespace persona::model::nn
