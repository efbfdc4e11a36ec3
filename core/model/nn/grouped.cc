#include "core/model/nn/grouped.h"

#include <ATen/Parallel.h>
#include <ATen/ThreadLocalState.h>

#include <functional>

#include "absl/strings/str_cat.h"
#include "core/model/nn/layers.h"

namespace persona::model::nn {
namespace {

namespace F = torch::nn::functional;

// x (P, N, in) @ W (P, out, in)^T + b (P, out) -> (P, N, out). In bf16 the
// bias is added inside the product (baddbmm), one pass over the output
// fewer; fp32 products go to BatchedMatmul's direct BLAS calls.
torch::Tensor Linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  if (bias.defined() && x.scalar_type() == torch::kBFloat16 && x.dim() == 3) {
    return torch::baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2));
  }
  auto y = BatchedMatmul(x, weight, /*transpose_b=*/true);
  return bias.defined() ? y + bias.unsqueeze(1) : y;
}

// Per-part LayerNorm of x (P, N, d) with fp32 weights (P, d), computed in
// fp32 and returned in x's dtype. The statistics need fp32 anyway (autocast
// runs layer_norm in fp32 for the same reason), and libtorch 1.13's CPU
// layer_norm has no vectorised bf16 kernel: 0.69 ms against 0.06 ms in fp32
// for one paper-size CMT call (docs/performance.md), a fifth of a bf16 window.
torch::Tensor LayerNorm(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias, double eps) {
  auto normed = F::layer_norm(x.to(torch::kFloat32), F::LayerNormFuncOptions({x.size(-1)}).eps(eps));
  return torch::addcmul(bias.unsqueeze(1), normed, weight.unsqueeze(1)).to(x.scalar_type());
}

// Rows of per-part tables (P, rows, d) for ids (P, B, T) -> (P, B, T, d).
torch::Tensor Embed(const torch::Tensor& table, const torch::Tensor& ids) {
  const int64_t groups = table.size(0), rows = table.size(1), dim = table.size(2);
  auto offsets = torch::arange(groups, ids.options()).view({groups, 1, 1}) * rows;
  auto picked = table.reshape({groups * rows, dim}).index_select(0, (ids + offsets).flatten());
  auto shape = ids.sizes().vec();
  shape.push_back(dim);
  return picked.view(shape);
}

// The pre-norm Transformer stack (TransformerStack) over x (P, B, L, d).
torch::Tensor Transformer(const GroupedTransformerWeights& w, const TransformerConfig& config, torch::Tensor x) {
  const int64_t groups = x.size(0), batch = x.size(1), length = x.size(2), dim = x.size(3);
  const int64_t heads = config.num_heads, head_dim = dim / heads;
  x = x.reshape({groups, batch * length, dim});
  for (const GroupedLayerWeights& layer : w.layers) {
    auto h = LayerNorm(x, layer.norm1_weight, layer.norm1_bias, 1e-5);
    auto qkv = Linear(h, layer.qkv_weight, layer.qkv_bias)
                   .view({groups, batch, length, 3, heads, head_dim})
                   .permute({3, 0, 1, 4, 2, 5});  // (3, P, B, H, L, head_dim)
    auto attended = Attention(qkv[0], qkv[1], qkv[2], {});  // (P, B, H, L, head_dim)
    attended = attended.permute({0, 1, 3, 2, 4}).reshape({groups, batch * length, dim});
    x = x + Linear(attended, layer.out_weight, layer.out_bias);
    h = LayerNorm(x, layer.norm2_weight, layer.norm2_bias, 1e-5);
    x = x + Linear(torch::gelu(Linear(h, layer.ff1_weight, layer.ff1_bias)), layer.ff2_weight, layer.ff2_bias);
  }
  x = LayerNorm(x, w.final_norm_weight, w.final_norm_bias, 1e-5);
  return x.view({groups, batch, length, dim});
}

// The head's hidden features (ClassifierHead::Hidden) of x (P, N, d), in
// fp32 whatever the body's precision.
torch::Tensor HeadHidden(const GroupedHeadWeights& w, const torch::Tensor& x) {
  auto h = torch::gelu(Linear(x.to(torch::kFloat32), w.dense_weight, w.dense_bias));
  return LayerNorm(h, w.norm_weight, w.norm_bias, 1e-12);
}

// Runs rows(begin, end) over [0, samples) in one chunk per intra-op thread,
// side by side (on CPU, outside any parallel region, when there are at
// least as many rows as threads), and concatenates the chunks along
// dimension 1, the batch dimension of (P, B, ...) outputs. Each chunk's
// operators then run single-threaded (nested parallel regions are serial).
// Rows of a batch never interact, so the result does not depend on the
// split. A lone guided window is two rows (conditional and unconditional):
// on two threads, run side by side they take 0.6x the time of both inside
// each operator, whose small products and elementwise steps do not divide
// well (docs/performance.md). With more threads than rows the operators
// keep the threads: the chunks alone would leave some idle.
torch::Tensor SplitRowsAcrossThreads(int64_t samples, const torch::Device& device,
                                     const std::function<torch::Tensor(int64_t, int64_t)>& rows) {
  const int64_t threads = at::get_num_threads();
  const int64_t chunks = device.is_cpu() && !at::in_parallel_region() && samples >= threads ? threads : 1;
  if (chunks <= 1) return rows(0, samples);
  std::vector<torch::Tensor> outputs(chunks);
  const at::ThreadLocalState caller;  // Inference mode and dispatch state, per thread.
  at::parallel_for(0, chunks, 1, [&](int64_t begin, int64_t end) {
    const at::ThreadLocalStateGuard same_state(caller);
    for (int64_t c = begin; c < end; ++c) outputs[c] = rows(samples * c / chunks, samples * (c + 1) / chunks);
  });
  return torch::cat(outputs, 1);
}

GroupedTransformerWeights ResolveTransformer(const StackedParameters& w, const TransformerConfig& config) {
  GroupedTransformerWeights resolved;
  // Norm parameters in fp32: LayerNorm computes in fp32.
  auto fp32 = [&](const std::string& name) { return w[name].to(torch::kFloat32); };
  for (int layer = 0; layer < config.num_layers; ++layer) {
    const std::string p = absl::StrCat("transformer.layers.", layer, ".");
    resolved.layers.push_back({fp32(p + "norm1.weight"), fp32(p + "norm1.bias"), w[p + "qkv.weight"],
                               w[p + "qkv.bias"], w[p + "out.weight"], w[p + "out.bias"], fp32(p + "norm2.weight"),
                               fp32(p + "norm2.bias"), w[p + "ff1.weight"], w[p + "ff1.bias"], w[p + "ff2.weight"],
                               w[p + "ff2.bias"]});
  }
  resolved.final_norm_weight = fp32("transformer.final_norm.weight");
  resolved.final_norm_bias = fp32("transformer.final_norm.bias");
  return resolved;
}

GroupedHeadWeights ResolveHead(const StackedParameters& w) {
  return {w.Fp32("head.dense.weight"), w.Fp32("head.dense.bias"), w.Fp32("head.norm.weight"),
          w.Fp32("head.norm.bias")};
}

}  // namespace

StackedParameters::StackedParameters(const std::vector<std::shared_ptr<torch::nn::Module>>& modules,
                                     const std::vector<std::string>& fp32_names)
    : groups_(static_cast<int64_t>(modules.size())) {
  torch::NoGradGuard no_grad;
  for (const auto& item : modules.front()->named_parameters()) {
    std::vector<torch::Tensor> parts;
    for (const auto& module : modules) parts.push_back(module->named_parameters()[item.key()]);
    stacked_[item.key()] = torch::stack(parts).contiguous();
  }
  for (const std::string& name : fp32_names) fp32_[name] = (*this)[name].to(torch::kFloat32);
}

const torch::Tensor& StackedParameters::operator[](const std::string& name) const {
  auto it = stacked_.find(name);
  TORCH_CHECK(it != stacked_.end(), "grouped transformer has no parameter ", name);
  return it->second;
}

const torch::Tensor& StackedParameters::Fp32(const std::string& name) const {
  auto it = fp32_.find(name);
  TORCH_CHECK(it != fp32_.end(), "grouped transformer has no parameter ", name);
  return it->second;
}

namespace {

template <typename Module>
std::vector<std::shared_ptr<torch::nn::Module>> AsModules(const std::vector<Module>& parts) {
  std::vector<std::shared_ptr<torch::nn::Module>> modules;
  for (const auto& part : parts) modules.push_back(part.ptr());
  return modules;
}

}  // namespace

GroupedContentTransformer::GroupedContentTransformer(const std::vector<ContentMaskedTransformer>& parts,
                                                     const TransformerConfig& config)
    : config_(config), mask_id_(parts.front()->mask_id()) {
  const StackedParameters w(AsModules(parts), {"head.dense.weight", "head.dense.bias", "head.norm.weight",
                                               "head.norm.bias", "head.out.weight", "head.out.bias"});
  transformer_ = ResolveTransformer(w, config);
  head_ = ResolveHead(w);
  head_out_weight_ = w.Fp32("head.out.weight");
  head_out_bias_ = w.Fp32("head.out.bias");
  speaker_embedding_ = w["speaker_embedding.weight"];  // (P, speakers, d)
  null_speaker_ = w["null_speaker"];
  speech_projection_weight_ = w["speech_projection.weight"];
  speech_projection_bias_ = w["speech_projection.bias"];
  null_speech_ = w["null_speech"];
  segment_embedding_ = w["segment_embedding.weight"];  // (P, 3, d)
  token_embedding_ = w["token_embedding.weight"];
  num_speakers_ = speaker_embedding_.size(1);
  positions_ = SinusoidalPositions(4096, config.latent_dim).to(speech_projection_weight_.options());
}

torch::Tensor GroupedContentTransformer::forward(const torch::Tensor& tokens, const torch::Tensor& speech,
                                                 const torch::Tensor& speaker_weights,
                                                 const torch::Tensor& use_condition) const {
  return SplitRowsAcrossThreads(tokens.size(1), tokens.device(), [&](int64_t begin, int64_t end) {
    return ForwardRows(tokens.narrow(1, begin, end - begin), speech.narrow(0, begin, end - begin),
                       speaker_weights.narrow(1, begin, end - begin), use_condition.narrow(0, begin, end - begin));
  });
}

torch::Tensor GroupedContentTransformer::ForwardRows(const torch::Tensor& tokens, const torch::Tensor& speech,
                                                     const torch::Tensor& speaker_weights,
                                                     const torch::Tensor& use_condition) const {
  const int64_t groups = tokens.size(0), batch = tokens.size(1), length = tokens.size(2);
  const int64_t dim = config_.latent_dim;
  auto positions = positions_.narrow(0, 0, length);
  auto condition = use_condition.view({1, batch, 1});
  // One-hot rows select a speaker's embedding exactly (fp32 or bf16).
  auto mixed_speaker = torch::bmm(speaker_weights.to(speaker_embedding_.dtype()), speaker_embedding_);
  auto speaker_token = torch::where(condition, mixed_speaker, null_speaker_.unsqueeze(1));  // (P, B, d)
  auto projected =
      Linear(speech.to(speech_projection_weight_.dtype()).reshape({1, batch * length, -1}).expand({groups, -1, -1}),
             speech_projection_weight_, speech_projection_bias_)
          .view({groups, batch, length, dim});
  auto speech_tokens = torch::where(condition.unsqueeze(-1), projected, null_speech_.view({groups, 1, 1, dim}));
  auto sequence = torch::cat({(speaker_token + segment_embedding_.select(1, 0).unsqueeze(1)).unsqueeze(2),
                              speech_tokens + positions + segment_embedding_.select(1, 1).view({groups, 1, 1, dim}),
                              Embed(token_embedding_, tokens) + positions +
                                  segment_embedding_.select(1, 2).view({groups, 1, 1, dim})},
                             2);
  auto hidden = Transformer(transformer_, config_, sequence)
                    .narrow(2, 1 + length, length)
                    .reshape({groups, batch * length, dim});
  return Linear(HeadHidden(head_, hidden), head_out_weight_, head_out_bias_).view({groups, batch, length, -1});
}

GroupedStyleTransformer::GroupedStyleTransformer(const std::vector<StyleResidualTransformer>& parts,
                                                 const TransformerConfig& config)
    : config_(config), num_style_layers_(parts.front()->num_style_layers()) {
  const StackedParameters w(AsModules(parts), {"head.dense.weight", "head.dense.bias", "head.norm.weight",
                                               "head.norm.bias", "style_embedding", "output_bias"});
  transformer_ = ResolveTransformer(w, config);
  head_ = ResolveHead(w);
  style_embedding_ = w["style_embedding"];
  style_embedding_fp32_ = w.Fp32("style_embedding");
  output_bias_fp32_ = w.Fp32("output_bias");
  content_embedding_ = w["content_embedding.weight"];
  null_style_ = w["null_style"];
  layer_embedding_ = w["layer_embedding.weight"];
  positions_ = SinusoidalPositions(4096, config.latent_dim).to(null_style_.options());
}

torch::Tensor GroupedStyleTransformer::InputEmbedding(const torch::Tensor& content) const {
  return Embed(content_embedding_, content);
}

torch::Tensor GroupedStyleTransformer::AddLayer(const torch::Tensor& history, const torch::Tensor& ids,
                                                int64_t layer) const {
  return history + Embed(style_embedding_.select(1, layer), ids);
}

torch::Tensor GroupedStyleTransformer::forward(const torch::Tensor& history, int64_t layer,
                                               const torch::Tensor& global_style,
                                               const torch::Tensor& use_condition) const {
  return SplitRowsAcrossThreads(history.size(1), history.device(), [&](int64_t begin, int64_t end) {
    return ForwardRows(history.narrow(1, begin, end - begin), layer, global_style.narrow(0, begin, end - begin),
                       use_condition.narrow(0, begin, end - begin));
  });
}

torch::Tensor GroupedStyleTransformer::ForwardRows(const torch::Tensor& history, int64_t layer,
                                                   const torch::Tensor& global_style,
                                                   const torch::Tensor& use_condition) const {
  const int64_t groups = history.size(0), batch = history.size(1), length = history.size(2);
  const int64_t dim = config_.latent_dim;
  auto style = global_style.to(history.dtype()).transpose(0, 1);  // (P, B, d)
  auto style_token = torch::where(use_condition.view({1, batch, 1}), style, null_style_.unsqueeze(1));
  auto layer_token = layer_embedding_.select(1, layer).view({groups, 1, 1, dim}).expand({groups, batch, 1, dim});
  auto sequence = torch::cat({style_token.unsqueeze(2), layer_token, history + positions_.narrow(0, 0, length)}, 2);
  auto hidden = HeadHidden(
      head_, Transformer(transformer_, config_, sequence).narrow(2, 2, length).reshape({groups, batch * length, dim}));
  // Tied projection: h . E_layer^T + b_layer.
  auto logits = BatchedMatmul(hidden, style_embedding_fp32_.select(1, layer), /*transpose_b=*/true) +
                output_bias_fp32_.select(1, layer).unsqueeze(1);
  return logits.view({groups, batch, length, -1});
}

}  // namespace persona::model::nn
