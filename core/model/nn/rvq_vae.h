// Stage 1 of PersonaGest: the semantic-guided RVQ-VAE (paper section 3.1,
// Appendix B.1), one encoder/decoder/quantiser stack per body part:
//   z^p = E_p(m^p);  z_c^p, z_s^p = RVQ(z^p)   (SMoC routes the content layer)
//   z_c = CPA(MSAF({z_c^p}, e_a));  m^p = D_p(z_c^p + z_s^p)
// plus the speech encoder (e_a), text embedding (e_w), semantic predictor psi
// and phoneme predictor phi used by its losses and by stage 2.
//
// libtorch modules; not thread-safe (one owner thread).
#ifndef PERSONA_CORE_MODEL_NN_RVQ_VAE_H_
#define PERSONA_CORE_MODEL_NN_RVQ_VAE_H_

#include <torch/torch.h>

#include <array>
#include <vector>

#include "core/model/model_config.h"
#include "core/model/nn/layers.h"
#include "core/model/nn/whisper_encoder.h"

namespace persona::model::nn {

constexpr int kNumParts = 4;  // upper, hands, lower, face (motion::BodyPart order).
constexpr int kFacePart = 3;
constexpr int kHandsPart = 1;
constexpr int kNumStyledParts = 3;  // upper, hands, lower: the parts with style layers

// Pre-activation residual conv block (MoMask): x + Drop(C1(ReLU(C3_d(ReLU(x))))).
class ResConvBlockImpl : public torch::nn::Module {
 public:
  ResConvBlockImpl(int64_t width, int64_t dilation, double dropout);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  torch::nn::Conv1d conv_dilated_{nullptr}, conv_pointwise_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
};
TORCH_MODULE(ResConvBlock);

// 1D conv motion encoder: (B, T, in_dim) -> (B, T / 2^down_t, code_dim).
class MotionEncoderImpl : public torch::nn::Module {
 public:
  MotionEncoderImpl(int64_t in_dim, const RvqConfig& config);
  torch::Tensor forward(const torch::Tensor& motion);

 private:
  torch::nn::Sequential net_{nullptr};
};
TORCH_MODULE(MotionEncoder);

// 1D conv motion decoder: (B, T', code_dim) -> (B, T' * 2^down_t, out_dim).
class MotionDecoderImpl : public torch::nn::Module {
 public:
  MotionDecoderImpl(int64_t out_dim, const RvqConfig& config);
  torch::Tensor forward(const torch::Tensor& latent);

 private:
  torch::nn::Sequential net_{nullptr};
};
TORCH_MODULE(MotionDecoder);

// One codebook with EMA updates and dead-code reset (MoMask's
// QuantizeEMAReset). The buffers code_sum, code_count and initialized are
// training state and are not part of the exported model.
class QuantizerImpl : public torch::nn::Module {
 public:
  QuantizerImpl(int64_t num_codes, int64_t dim, double decay);

  // Picks a code per row of x (N, dim). `allowed` (N, num_codes) bool limits
  // the search (SMoC); `gumbel_tau` (N) enables Gumbel sampling with a per-row
  // temperature (training); otherwise deterministic nearest neighbour.
  torch::Tensor SelectCodes(const torch::Tensor& x, const torch::Tensor& allowed = {},
                            const torch::Tensor& gumbel_tau = {});
  // Rows of the codebook for `indices` (any shape); index -1 gives zeros.
  torch::Tensor Lookup(const torch::Tensor& indices) const;
  // EMA update of the codebook from x and its chosen codes; initialises the
  // codebook from the first batch. No gradient.
  void UpdateEma(const torch::Tensor& x, const torch::Tensor& indices);
  // Perplexity of the code usage in `indices`.
  double Perplexity(const torch::Tensor& indices) const;

  torch::Tensor codebook;     // (num_codes, dim)
  torch::Tensor code_sum;     // (num_codes, dim), training state
  torch::Tensor code_count;   // (num_codes), training state
  torch::Tensor initialized;  // scalar, training state

 private:
  int64_t num_codes_;
  double decay_;
};
TORCH_MODULE(Quantizer);

// Default speech encoder: conv stack over the data layer's 30 fps features
// (log-mel, onset, RMS): (B, W, feature_dims) -> (B, W / 4, code_dim).
// `dropout` on the output features (training only).
class ConvSpeechEncoderImpl : public torch::nn::Module {
 public:
  ConvSpeechEncoderImpl(int64_t feature_dims, int64_t hidden, int64_t code_dim, int64_t down_t,
                        double dropout = 0.0);
  torch::Tensor forward(const torch::Tensor& frame_features);

 private:
  torch::nn::LayerNorm input_norm_{nullptr};
  torch::nn::Sequential net_{nullptr};
  double dropout_ = 0.0;
};
TORCH_MODULE(ConvSpeechEncoder);

// Hashed word embedding pooled to token rate: (B, W) ids -> (B, W/4, dim).
class TextEmbeddingImpl : public torch::nn::Module {
 public:
  TextEmbeddingImpl(int64_t num_buckets, int64_t dim, int64_t downsample);
  torch::Tensor forward(const torch::Tensor& word_ids);

 private:
  int64_t downsample_;
  torch::nn::Embedding embedding_{nullptr};
};
TORCH_MODULE(TextEmbedding);

// psi: per-token semantic category logits from [e_a; e_w].
class SemanticPredictorImpl : public torch::nn::Module {
 public:
  SemanticPredictorImpl(int64_t dim, int64_t num_classes);
  torch::Tensor forward(const torch::Tensor& speech, const torch::Tensor& text);

 private:
  torch::nn::Conv1d conv_{nullptr}, out_{nullptr};
};
TORCH_MODULE(SemanticPredictor);

// Multi-Scale Audio Fusion: injects speech into each part's content latent
// through cross-attention with gated residuals.
class MsafImpl : public torch::nn::Module {
 public:
  MsafImpl(int64_t dim, int64_t num_heads);
  // content: kNumParts tensors (B, T', D); speech e_a (B, T', D).
  std::vector<torch::Tensor> forward(const std::vector<torch::Tensor>& content,
                                     const torch::Tensor& speech);

 private:
  torch::nn::Sequential prosody_{nullptr};  // Shared LN, Linear, GELU, Linear.
  torch::nn::Sequential fuse_{nullptr};     // MLP over the multi-scale tokens.
  torch::Tensor scale_embedding_;           // (3, D): 1x, 2x, 4x.
  torch::nn::Linear hands_query_{nullptr};  // Projects the hands velocity.
  torch::Tensor global_query_;              // Q_learn, (1, 1, D).
  MultiHeadAttention global_attention_{nullptr};
  torch::nn::ModuleList query_norms_;       // Per part LN(z + global).
  torch::nn::ModuleList cross_attention_;   // Per part MHCA.
  torch::nn::ModuleList gates_;             // Per part Linear(D, 1).
};
TORCH_MODULE(Msaf);

// Cross-Part Attention: the parts at each time step are a 4-token sequence.
class CpaImpl : public torch::nn::Module {
 public:
  CpaImpl(int64_t dim, int64_t num_heads, int64_t num_layers);
  std::vector<torch::Tensor> forward(const std::vector<torch::Tensor>& content);

 private:
  torch::Tensor part_embedding_;  // (kNumParts, D)
  torch::nn::ModuleList layers_;
};
TORCH_MODULE(Cpa);

// phi: phoneme classifier on content latents (NaturalSpeech3-style residual
// units with SnakeBeta and weight-normalised convolutions).
class PhonemePredictorImpl : public torch::nn::Module {
 public:
  PhonemePredictorImpl(int64_t dim, int64_t hidden, int64_t num_classes);
  torch::Tensor forward(const torch::Tensor& content);  // (B, T', D) -> (B, T', classes)

 private:
  torch::nn::Conv1d input_{nullptr};
  std::vector<std::array<torch::Tensor, 6>> units_;  // per unit: v1, g1, b1, v2, g2, b2
  std::vector<std::array<torch::Tensor, 4>> snakes_;  // per unit: alpha1, beta1, alpha2, beta2
  torch::Tensor final_alpha_, final_beta_;
  torch::nn::Linear head_{nullptr};
};
TORCH_MODULE(PhonemePredictor);

// Everything the RVQ-VAE computes for a batch, for the losses and stage 2.
struct RvqForward {
  std::vector<torch::Tensor> latents;            // z^p, (B, T', D)
  std::vector<torch::Tensor> content;            // z_c^p straight-through
  std::vector<torch::Tensor> style;              // z_s^p (zeros for face)
  // z^p minus its (detached) content code: the continuous style residual,
  // before the style layers quantise it (B, T', D). The contrastive loss
  // shapes this one: through the quantised z_s^p it only reaches the encoder
  // by the straight-through estimate of randomly sampled codes, and it pushed
  // the latents apart faster than the codebooks follow (docs/training.md).
  std::vector<torch::Tensor> style_residual;
  std::vector<torch::Tensor> indices;            // (B, T', Q_p) long, -1 = dropped
  std::vector<torch::Tensor> reconstruction;     // m^p, (B, T, D_p)
  torch::Tensor speech;                          // e_a
  torch::Tensor semantic_logits;                 // (B, T', classes)
  torch::Tensor commit_loss;                     // Sum over parts, mean over layers.
  std::vector<double> perplexity;                // Content layer, per part.
};

class RvqVaeImpl : public torch::nn::Module {
 public:
  RvqVaeImpl(const ModelConfig& config, const std::vector<int64_t>& part_dims,
             int64_t audio_feature_dims);

  // e_a from the 30 fps features (B, W, F) or, for Whisper, the 100 Hz mel
  // (B, M, 80). Both are accepted; the configured encoder picks its input.
  torch::Tensor EncodeSpeech(const torch::Tensor& frame_features, const torch::Tensor& mel);
  // e_w, or zeros (B, T', D) when word_ids is undefined (no transcript).
  torch::Tensor EncodeText(const torch::Tensor& word_ids, int64_t batch, int64_t tokens);
  torch::Tensor SemanticLogits(const torch::Tensor& speech, const torch::Tensor& text);
  // SMoC search mask (N, num_codes) from logits (N, classes): the union of
  // the top active_regions regions.
  torch::Tensor RegionMask(const torch::Tensor& semantic_logits) const;

  // Full forward for training: parts are normalised features (B, T, D_p);
  // intensity (B, T') in [0, 1] or undefined.
  RvqForward forward(const std::vector<torch::Tensor>& parts, const torch::Tensor& frame_features,
                     const torch::Tensor& mel, const torch::Tensor& word_ids,
                     const torch::Tensor& intensity);

  // Deterministic token indices of normalised part features: per part
  // (B, T', Q_p). Without `semantic_logits` the content layer searches every
  // region (a style reference clip has no speech).
  std::vector<torch::Tensor> Tokenize(const std::vector<torch::Tensor>& parts,
                                      const torch::Tensor& semantic_logits = {});

  // Content and style latents from indices (B, T', Q_p), -1 = absent layer.
  torch::Tensor ContentLatent(int part, const torch::Tensor& content_indices) const;
  torch::Tensor StyleLatent(int part, const torch::Tensor& style_indices) const;

  // MSAF + CPA over the content latents, then the part decoders.
  std::vector<torch::Tensor> Decode(const std::vector<torch::Tensor>& content,
                                    const std::vector<torch::Tensor>& style,
                                    const torch::Tensor& speech);

  // Phoneme logits of a part's content latent (training loss).
  torch::Tensor PhonemeLogits(const torch::Tensor& content) { return phonemes_(content); }

  const Quantizer& quantizer(int part, int layer) const { return quantizers_[part][layer]; }
  Quantizer& quantizer(int part, int layer) { return quantizers_[part][layer]; }
  int num_layers(int part) const { return static_cast<int>(quantizers_[part].size()); }
  const ModelConfig& config() const { return config_; }

 private:
  ModelConfig config_;
  std::vector<MotionEncoder> encoders_;
  std::vector<MotionDecoder> decoders_;
  std::vector<std::vector<Quantizer>> quantizers_;
  ConvSpeechEncoder conv_speech_{nullptr};
  WhisperSpeechEncoder whisper_speech_{nullptr};
  TextEmbedding text_{nullptr};
  SemanticPredictor semantic_{nullptr};
  Msaf msaf_{nullptr};
  Cpa cpa_{nullptr};
  PhonemePredictor phonemes_{nullptr};
};
TORCH_MODULE(RvqVae);

// Names of the parts in module paths and checkpoints: "upper", "hands", ...
const char* PartKey(int part);

}  // namespace persona::model::nn

#endif  // PERSONA_CORE_MODEL_NN_RVQ_VAE_H_
