// Stage 2 of PersonaGest (paper section 3.2): per body part, a Content
// Masked Transformer (CMT) predicting content tokens from speech and speaker,
// and a Style Residual Transformer (SRT) predicting the style layers one at
// a time from the content tokens and a reference clip's style tokens.
//
// libtorch modules; not thread-safe.
#ifndef PERSONA_CORE_MODEL_NN_GENERATORS_H_
#define PERSONA_CORE_MODEL_NN_GENERATORS_H_

#include <torch/torch.h>

#include "core/model/model_config.h"
#include "core/model/nn/layers.h"

namespace persona::model::nn {

// Sequence: [speaker; speech tokens (T'); motion tokens (T')]. Token ids are
// codes 0..num_codes-1 or mask_id() = num_codes.
class ContentMaskedTransformerImpl : public torch::nn::Module {
 public:
  ContentMaskedTransformerImpl(const TransformerConfig& config, int64_t num_codes,
                               int64_t speech_dim, int64_t num_speakers, int64_t tokens);

  // tokens (B, T') long; speech (B, T', speech_dim); speaker (B) long;
  // use_condition (B) bool: false replaces speaker and speech by the learned
  // null condition (classifier-free guidance). Returns logits (B, T', codes).
  torch::Tensor forward(const torch::Tensor& tokens, const torch::Tensor& speech,
                        const torch::Tensor& speaker, const torch::Tensor& use_condition);

  int64_t mask_id() const { return num_codes_; }
  int64_t num_codes() const { return num_codes_; }

 private:
  int64_t num_codes_;
  torch::Tensor positions_;  // (T', d), not a parameter
  torch::nn::Embedding token_embedding_{nullptr}, speaker_embedding_{nullptr},
      segment_embedding_{nullptr};
  torch::nn::Linear speech_projection_{nullptr};
  torch::Tensor null_speaker_, null_speech_;
  torch::nn::Dropout dropout_{nullptr};
  TransformerStack transformer_{nullptr};
  ClassifierHead head_{nullptr};
};
TORCH_MODULE(ContentMaskedTransformer);

// Sequence: [global style; layer j; tokens (T')], where a token is the sum of
// its content embedding and the embeddings of style layers 1..j-1. The
// output projection of layer j is tied to the input embedding of layer j.
class StyleResidualTransformerImpl : public torch::nn::Module {
 public:
  StyleResidualTransformerImpl(const TransformerConfig& config, int64_t num_codes,
                               int64_t num_style_layers, int64_t tokens);

  // The conditioning global style token from reference style tokens
  // (B, T_r, num_style_layers); reference_padding (B, T_r) bool, true = pad.
  torch::Tensor GlobalStyle(const torch::Tensor& reference_tokens,
                            const torch::Tensor& reference_padding = {});
  // Sum of the content embedding and style layers [0, layer) of `style`
  // (B, T', >= layer), the input for predicting style layer `layer` (0-based).
  torch::Tensor InputEmbedding(const torch::Tensor& content, const torch::Tensor& style, int64_t layer);
  // Adds style layer `layer`'s embedding of `ids` (B, T') to `history`.
  torch::Tensor AddLayer(const torch::Tensor& history, const torch::Tensor& ids, int64_t layer);
  // Logits (B, T', codes) for style layer `layer` (per-sample, (B) long)
  // given the input embedding (B, T', d), global style (B, d) and
  // use_condition (B) bool.
  torch::Tensor forward(const torch::Tensor& input_embedding, const torch::Tensor& layer,
                        const torch::Tensor& global_style, const torch::Tensor& use_condition);

  int64_t num_style_layers() const { return num_style_layers_; }

 private:
  int64_t num_style_layers_;
  torch::Tensor positions_;
  torch::nn::Embedding content_embedding_{nullptr}, layer_embedding_{nullptr};
  torch::Tensor style_embedding_;  // (num_style_layers, num_codes, d), tied output
  torch::Tensor output_bias_;      // (num_style_layers, num_codes)
  torch::Tensor style_query_, null_style_;
  MultiHeadAttention style_attention_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  TransformerStack transformer_{nullptr};
  ClassifierHead head_{nullptr};
};
TORCH_MODULE(StyleResidualTransformer);

}  // namespace persona::model::nn

#endif  // PERSONA_CORE_MODEL_NN_GENERATORS_H_
