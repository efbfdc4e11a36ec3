// Transformer building blocks shared by every PersonaGest network: multi-head
// attention (self and cross), pre-norm Transformer layers and stacks, the
// sinusoidal position table and an MLP head.
//
// libtorch modules: include only from core/model and core/train sources.
// A module instance is not thread-safe; the inference worker owns its model.
#ifndef PERSONA_CORE_MODEL_NN_LAYERS_H_
#define PERSONA_CORE_MODEL_NN_LAYERS_H_

#include <torch/torch.h>

namespace persona::model::nn {

// Sinusoidal positions (Vaswani et al.), shape (length, dim). Not a
// parameter, so checkpoints do not carry it.
torch::Tensor SinusoidalPositions(int64_t length, int64_t dim);

// Multi-head attention with separate query/key/value projections.
class MultiHeadAttentionImpl : public torch::nn::Module {
 public:
  MultiHeadAttentionImpl(int64_t model_dim, int64_t num_heads, int64_t key_value_dim = 0);
  // query (B, Lq, model_dim), key/value (B, Lk, key_value_dim).
  // key_padding_mask: optional bool (B, Lk), true = ignore that key.
  torch::Tensor forward(const torch::Tensor& query, const torch::Tensor& key,
                        const torch::Tensor& value, const torch::Tensor& key_padding_mask = {});

 private:
  int64_t num_heads_;
  int64_t head_dim_;
  torch::nn::Linear q_proj_{nullptr}, k_proj_{nullptr}, v_proj_{nullptr}, out_proj_{nullptr};
};
TORCH_MODULE(MultiHeadAttention);

// a @ b (or a @ b^T with transpose_b) over the last two dimensions, with
// any leading batch dimensions. Debian's libtorch has no MKL, so torch::bmm
// runs its batch as one dispatcher round-trip (select, select, addmm) per
// matrix, which dominated decoding (docs/performance.md); for float32 CPU
// tensors outside autograd this issues the BLAS calls directly instead.
torch::Tensor BatchedMatmul(const torch::Tensor& a, const torch::Tensor& b, bool transpose_b);

// Scaled dot-product attention over (B, H, L, head_dim) tensors.
torch::Tensor Attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                        const torch::Tensor& key_padding_mask);

// Pre-norm Transformer encoder layer: x + Attn(LN(x)), then x + FFN(LN(x)),
// GELU feed-forward. Pre-norm (rather than MoMask's post-norm) trains stably
// on small data; see docs/model.md.
class TransformerLayerImpl : public torch::nn::Module {
 public:
  TransformerLayerImpl(int64_t dim, int64_t num_heads, int64_t ff_dim, double dropout);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& key_padding_mask = {});

 private:
  int64_t num_heads_;
  torch::nn::LayerNorm norm1_{nullptr}, norm2_{nullptr};
  torch::nn::Linear qkv_{nullptr}, out_{nullptr}, ff1_{nullptr}, ff2_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
};
TORCH_MODULE(TransformerLayer);

// `num_layers` TransformerLayers followed by a final LayerNorm.
class TransformerStackImpl : public torch::nn::Module {
 public:
  TransformerStackImpl(int64_t num_layers, int64_t dim, int64_t num_heads, int64_t ff_dim,
                       double dropout);
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& key_padding_mask = {});

 private:
  torch::nn::ModuleList layers_;
  torch::nn::LayerNorm final_norm_{nullptr};
};
TORCH_MODULE(TransformerStack);

// Token classifier head as in MoMask: Linear, GELU, LayerNorm, Linear.
// num_classes = 0 omits the last Linear (for weight-tied projections).
class ClassifierHeadImpl : public torch::nn::Module {
 public:
  ClassifierHeadImpl(int64_t dim, int64_t num_classes);
  torch::Tensor forward(const torch::Tensor& x);
  // The hidden features before the last projection (for weight-tied heads).
  torch::Tensor Hidden(const torch::Tensor& x);

 private:
  torch::nn::Linear dense_{nullptr}, out_{nullptr};
  torch::nn::LayerNorm norm_{nullptr};
};
TORCH_MODULE(ClassifierHead);

// Initialises Linear/Embedding weights ~ N(0, 0.02) with zero bias and
// LayerNorms to (1, 0), MoMask's scheme for its transformers.
void InitTransformerWeights(torch::nn::Module& module);

}  // namespace persona::model::nn

#endif  // PERSONA_CORE_MODEL_NN_LAYERS_H_
