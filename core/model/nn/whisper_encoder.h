// The paper's speech encoder: OpenAI Whisper-base's audio encoder (frozen),
// followed by a trainable projection to the RVQ latent size and pooling to
// the token rate. Module and parameter names inside `encoder` follow
// OpenAI's state dict ("conv1.weight", "blocks.0.attn.query.weight", ...) so
// converted weights load by name; docs/checkpoint.md has the recipe.
//
// Weights cannot be shipped or downloaded here; without an operator's file
// the encoder runs on random weights (tests: shapes and determinism only).
// Not thread-safe.
#ifndef PERSONA_CORE_MODEL_NN_WHISPER_ENCODER_H_
#define PERSONA_CORE_MODEL_NN_WHISPER_ENCODER_H_

#include <torch/torch.h>

#include "core/model/model_config.h"

namespace persona::model::nn {

// One Whisper residual attention block (pre-norm, GELU MLP).
class WhisperBlockImpl : public torch::nn::Module {
 public:
  WhisperBlockImpl(int64_t state, int64_t heads);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  int64_t heads_;
  torch::nn::LayerNorm attn_ln_{nullptr}, mlp_ln_{nullptr};
  torch::nn::Linear query_{nullptr}, key_{nullptr}, value_{nullptr}, out_{nullptr};
  torch::nn::Linear mlp_in_{nullptr}, mlp_out_{nullptr};
};
TORCH_MODULE(WhisperBlock);

// Whisper's AudioEncoder: conv1, conv2 (stride 2), sinusoidal positions,
// `layers` blocks, ln_post. (B, M, 80) mel at 100 Hz -> (B, ceil(M/2), state).
class WhisperAudioEncoderImpl : public torch::nn::Module {
 public:
  explicit WhisperAudioEncoderImpl(const SpeechEncoderConfig& config);
  torch::Tensor forward(const torch::Tensor& mel);

 private:
  torch::nn::Conv1d conv1_{nullptr}, conv2_{nullptr};
  torch::Tensor positional_embedding_;
  torch::nn::ModuleList blocks_;
  torch::nn::LayerNorm ln_post_{nullptr};
};
TORCH_MODULE(WhisperAudioEncoder);

// Frozen Whisper encoder + trainable projection: (B, M, 80) -> (B, tokens, code_dim).
class WhisperSpeechEncoderImpl : public torch::nn::Module {
 public:
  WhisperSpeechEncoderImpl(const SpeechEncoderConfig& config, int64_t code_dim);
  torch::Tensor forward(const torch::Tensor& mel, int64_t tokens);
  WhisperAudioEncoder& encoder() { return encoder_; }

 private:
  WhisperAudioEncoder encoder_{nullptr};
  torch::nn::Linear projection_{nullptr};
};
TORCH_MODULE(WhisperSpeechEncoder);

}  // namespace persona::model::nn

#endif  // PERSONA_CORE_MODEL_NN_WHISPER_ENCODER_H_
