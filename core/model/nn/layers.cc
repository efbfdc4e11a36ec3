#include "core/model/nn/layers.h"

#include <ATen/Parallel.h>
#include <cblas.h>

#include <algorithm>
#include <cmath>

namespace persona::model::nn {

torch::Tensor SinusoidalPositions(int64_t length, int64_t dim) {
  auto position = torch::arange(length, torch::kFloat32).unsqueeze(1);
  auto div = torch::exp(torch::arange(0, dim, 2, torch::kFloat32) * (-std::log(10000.0) / dim));
  auto table = torch::zeros({length, dim});
  table.index_put_({torch::indexing::Slice(), torch::indexing::Slice(0, dim, 2)},
                   torch::sin(position * div));
  table.index_put_({torch::indexing::Slice(), torch::indexing::Slice(1, dim, 2)},
                   torch::cos(position * div).narrow(1, 0, dim / 2));
  return table;
}

torch::Tensor BatchedMatmul(const torch::Tensor& a, const torch::Tensor& b, bool transpose_b) {
  const bool direct = a.device().is_cpu() && a.scalar_type() == torch::kFloat32 &&
                      b.scalar_type() == torch::kFloat32 && !torch::GradMode::is_enabled() && a.dim() >= 3 &&
                      a.dim() == b.dim();
  if (!direct) return torch::matmul(a, transpose_b ? b.transpose(-2, -1) : b);
  const int64_t m = a.size(-2), k = a.size(-1);
  const int64_t n = transpose_b ? b.size(-2) : b.size(-1);
  auto a3 = a.reshape({-1, m, k}).contiguous();
  auto b3 = b.reshape({-1, b.size(-2), b.size(-1)}).contiguous();
  const int64_t batch = a3.size(0);
  TORCH_CHECK(b3.size(0) == batch, "BatchedMatmul: batch sizes differ");
  TORCH_CHECK((transpose_b ? b3.size(2) : b3.size(1)) == k, "BatchedMatmul: inner dimensions differ");
  std::vector<int64_t> shape = a.sizes().vec();
  shape.back() = n;
  auto out = torch::empty({batch, m, n}, a3.options());
  const float* pa = a3.data_ptr<float>();
  const float* pb = b3.data_ptr<float>();
  float* pc = out.data_ptr<float>();
  const int64_t b_stride = b3.size(1) * b3.size(2);
  // Parallel only in chunks of at least ~4M multiply-adds: waking the
  // OpenMP team costs more than a smaller product takes.
  const int64_t grain = std::max<int64_t>(1, (int64_t{4} << 20) / std::max<int64_t>(1, m * n * k));
  at::parallel_for(0, batch, grain, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      cblas_sgemm(CblasRowMajor, CblasNoTrans, transpose_b ? CblasTrans : CblasNoTrans, static_cast<int>(m),
                  static_cast<int>(n), static_cast<int>(k), 1.0f, pa + i * m * k, static_cast<int>(k),
                  pb + i * b_stride, static_cast<int>(b3.size(2)), 0.0f, pc + i * m * n, static_cast<int>(n));
    }
  });
  return out.view(shape);
}

torch::Tensor Attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                        const torch::Tensor& key_padding_mask) {
  const double scale = 1.0 / std::sqrt(static_cast<double>(q.size(-1)));
  auto scores = BatchedMatmul(q, k, /*transpose_b=*/true) * scale;
  if (key_padding_mask.defined()) {
    scores = scores.masked_fill(key_padding_mask.unsqueeze(1).unsqueeze(2),
                                -std::numeric_limits<float>::infinity());
  }
  return BatchedMatmul(torch::softmax(scores, -1), v, /*transpose_b=*/false);
}

MultiHeadAttentionImpl::MultiHeadAttentionImpl(int64_t model_dim, int64_t num_heads,
                                               int64_t key_value_dim)
    : num_heads_(num_heads), head_dim_(model_dim / num_heads) {
  const int64_t kv_dim = key_value_dim > 0 ? key_value_dim : model_dim;
  q_proj_ = register_module("q_proj", torch::nn::Linear(model_dim, model_dim));
  k_proj_ = register_module("k_proj", torch::nn::Linear(kv_dim, model_dim));
  v_proj_ = register_module("v_proj", torch::nn::Linear(kv_dim, model_dim));
  out_proj_ = register_module("out_proj", torch::nn::Linear(model_dim, model_dim));
}

torch::Tensor MultiHeadAttentionImpl::forward(const torch::Tensor& query, const torch::Tensor& key,
                                              const torch::Tensor& value,
                                              const torch::Tensor& key_padding_mask) {
  const int64_t batch = query.size(0);
  auto split = [&](const torch::Tensor& x) {
    return x.view({batch, x.size(1), num_heads_, head_dim_}).transpose(1, 2);
  };
  auto q = split(q_proj_(query));
  auto k = split(k_proj_(key));
  auto v = split(v_proj_(value));
  auto attended = Attention(q, k, v, key_padding_mask);
  return out_proj_(attended.transpose(1, 2).reshape({batch, query.size(1), -1}));
}

TransformerLayerImpl::TransformerLayerImpl(int64_t dim, int64_t num_heads, int64_t ff_dim,
                                           double dropout)
    : num_heads_(num_heads) {
  norm1_ = register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})));
  norm2_ = register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})));
  qkv_ = register_module("qkv", torch::nn::Linear(dim, 3 * dim));
  out_ = register_module("out", torch::nn::Linear(dim, dim));
  ff1_ = register_module("ff1", torch::nn::Linear(dim, ff_dim));
  ff2_ = register_module("ff2", torch::nn::Linear(ff_dim, dim));
  dropout_ = register_module("dropout", torch::nn::Dropout(dropout));
}

torch::Tensor TransformerLayerImpl::forward(const torch::Tensor& x,
                                            const torch::Tensor& key_padding_mask) {
  const int64_t batch = x.size(0), length = x.size(1), dim = x.size(2);
  // One fused projection for q, k and v: fewer, larger matrix products.
  auto qkv = qkv_(norm1_(x)).view({batch, length, 3, num_heads_, dim / num_heads_});
  qkv = qkv.permute({2, 0, 3, 1, 4});  // (3, B, H, L, head_dim)
  auto attended = Attention(qkv[0], qkv[1], qkv[2], key_padding_mask);
  auto h = x + dropout_(out_(attended.transpose(1, 2).reshape({batch, length, dim})));
  return h + dropout_(ff2_(torch::gelu(ff1_(norm2_(h)))));
}

TransformerStackImpl::TransformerStackImpl(int64_t num_layers, int64_t dim, int64_t num_heads,
                                           int64_t ff_dim, double dropout) {
  layers_ = register_module("layers", torch::nn::ModuleList());
  for (int64_t i = 0; i < num_layers; ++i) {
    layers_->push_back(TransformerLayer(dim, num_heads, ff_dim, dropout));
  }
  final_norm_ =
      register_module("final_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})));
}

torch::Tensor TransformerStackImpl::forward(torch::Tensor x,
                                            const torch::Tensor& key_padding_mask) {
  for (const auto& layer : *layers_) {
    x = layer->as<TransformerLayer>()->forward(x, key_padding_mask);
  }
  return final_norm_(x);
}

ClassifierHeadImpl::ClassifierHeadImpl(int64_t dim, int64_t num_classes) {
  dense_ = register_module("dense", torch::nn::Linear(dim, dim));
  norm_ = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim}).eps(1e-12)));
  if (num_classes > 0) out_ = register_module("out", torch::nn::Linear(dim, num_classes));
}

torch::Tensor ClassifierHeadImpl::Hidden(const torch::Tensor& x) {
  return norm_(torch::gelu(dense_(x)));
}

torch::Tensor ClassifierHeadImpl::forward(const torch::Tensor& x) { return out_(Hidden(x)); }

void InitTransformerWeights(torch::nn::Module& module) {
  torch::NoGradGuard no_grad;
  // include_self=false: this runs from constructors, before the module is
  // owned by a shared_ptr (and the root is never a Linear anyway).
  for (auto& child : module.modules(/*include_self=*/false)) {
    if (auto* linear = child->as<torch::nn::Linear>()) {
      linear->weight.normal_(0.0, 0.02);
      if (linear->bias.defined()) linear->bias.zero_();
    } else if (auto* embedding = child->as<torch::nn::Embedding>()) {
      embedding->weight.normal_(0.0, 0.02);
    } else if (auto* norm = child->as<torch::nn::LayerNorm>()) {
      if (norm->weight.defined()) norm->weight.fill_(1.0);
      if (norm->bias.defined()) norm->bias.zero_();
    }
  }
}

}  // namespace persona::model::nn
