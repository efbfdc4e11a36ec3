// Inference-only "grouped" execution of the per-part transformers: the four
// Content Masked Transformers (and the three Style Residual Transformers)
// have identical shapes, so their weights are stacked once and each layer
// runs as one batched product over the parts instead of one call per part.
// Decoding issues thousands of small operations per window; grouping divides
// their number by the part count (docs/performance.md). The math is that of
// ContentMaskedTransformer / StyleResidualTransformer in eval mode
// (generation_test checks they agree).
//
// Snapshots the weights at construction, each resolved by name once:
// rebuild after the weights change.
// Not thread-safe (one owner, like the model).
#ifndef PERSONA_CORE_MODEL_NN_GROUPED_H_
#define PERSONA_CORE_MODEL_NN_GROUPED_H_

#include <torch/torch.h>

#include <map>
#include <string>
#include <vector>

#include "core/model/nn/generators.h"

namespace persona::model::nn {

// Parameters of P identically shaped modules stacked on a new first
// dimension, by parameter name.
class StackedParameters {
 public:
  // Keeps an fp32 copy of the parameters named in `fp32_names`.
  StackedParameters(const std::vector<std::shared_ptr<torch::nn::Module>>& modules,
                    const std::vector<std::string>& fp32_names);
  const torch::Tensor& operator[](const std::string& name) const;
  // The fp32 copy of parameter `name` (the same tensor when it is fp32), for
  // the classifier heads: bf16 logits (8-bit mantissa), amplified by the
  // guidance scale, flip token choices (precision_test measures the effect).
  const torch::Tensor& Fp32(const std::string& name) const;
  int64_t groups() const { return groups_; }

 private:
  int64_t groups_;
  std::map<std::string, torch::Tensor> stacked_;
  std::map<std::string, torch::Tensor> fp32_;
};

// One pre-norm Transformer layer's stacked weights, resolved by name once;
// the norms' in fp32 (LayerNorm computes in fp32), the rest in the body's
// precision.
struct GroupedLayerWeights {
  torch::Tensor norm1_weight, norm1_bias, qkv_weight, qkv_bias, out_weight, out_bias;
  torch::Tensor norm2_weight, norm2_bias, ff1_weight, ff1_bias, ff2_weight, ff2_bias;
};

// A TransformerStack's stacked weights.
struct GroupedTransformerWeights {
  std::vector<GroupedLayerWeights> layers;
  torch::Tensor final_norm_weight, final_norm_bias;
};

// A ClassifierHead's hidden-layer weights, fp32 (see StackedParameters::Fp32).
struct GroupedHeadWeights {
  torch::Tensor dense_weight, dense_bias, norm_weight, norm_bias;
};

class GroupedContentTransformer {
 public:
  GroupedContentTransformer(const std::vector<ContentMaskedTransformer>& parts, const TransformerConfig& config);

  // tokens (P, B, T) long; speech (B, T, speech_dim); speaker_weights
  // (P, B, speakers) float: each part's speaker token is this mix of its
  // speaker embeddings (one-hot for a speaker id); use_condition (B) bool.
  // Returns logits (P, B, T, codes).
  torch::Tensor forward(const torch::Tensor& tokens, const torch::Tensor& speech,
                        const torch::Tensor& speaker_weights, const torch::Tensor& use_condition) const;
  int64_t mask_id() const { return mask_id_; }
  int64_t num_speakers() const { return num_speakers_; }

 private:
  // forward over one chunk of the batch (forward splits the rows across
  // the intra-op threads).
  torch::Tensor ForwardRows(const torch::Tensor& tokens, const torch::Tensor& speech,
                            const torch::Tensor& speaker_weights, const torch::Tensor& use_condition) const;

  TransformerConfig config_;
  GroupedTransformerWeights transformer_;
  GroupedHeadWeights head_;
  torch::Tensor head_out_weight_, head_out_bias_;  // fp32
  torch::Tensor speaker_embedding_, null_speaker_, speech_projection_weight_, speech_projection_bias_;
  torch::Tensor null_speech_, segment_embedding_, token_embedding_;
  int64_t mask_id_;
  int64_t num_speakers_;
  torch::Tensor positions_;
};

class GroupedStyleTransformer {
 public:
  GroupedStyleTransformer(const std::vector<StyleResidualTransformer>& parts, const TransformerConfig& config);

  // content (P, B, T) long -> the embedding sum (P, B, T, d) before any style layer.
  torch::Tensor InputEmbedding(const torch::Tensor& content) const;
  // Adds style layer `layer`'s embedding of ids (P, B, T).
  torch::Tensor AddLayer(const torch::Tensor& history, const torch::Tensor& ids, int64_t layer) const;
  // Logits (P, B, T, codes) for style layer `layer`; global_style (B, P, d).
  torch::Tensor forward(const torch::Tensor& history, int64_t layer, const torch::Tensor& global_style,
                        const torch::Tensor& use_condition) const;
  int64_t num_style_layers() const { return num_style_layers_; }

 private:
  torch::Tensor ForwardRows(const torch::Tensor& history, int64_t layer, const torch::Tensor& global_style,
                            const torch::Tensor& use_condition) const;

  TransformerConfig config_;
  GroupedTransformerWeights transformer_;
  GroupedHeadWeights head_;
  torch::Tensor style_embedding_, style_embedding_fp32_, output_bias_fp32_;
  torch::Tensor content_embedding_, null_style_, layer_embedding_;
  int64_t num_style_layers_;
  torch::Tensor positions_;
};

}  // namespace persona::model::nn

#endif  // PERSONA_CORE_MODEL_NN_GROUPED_H_
