#include "core/model/nn/speech_face.h"

namespace persona::model::nn {
namespace {

constexpr int64_t kInputKernel = 5;
constexpr int64_t kDilations[] = {1, 2, 4, 8};

torch::nn::Conv1d Conv(int64_t in, int64_t out, int64_t kernel, int64_t dilation = 1) {
  return torch::nn::Conv1d(
      torch::nn::Conv1dOptions(in, out, kernel).padding(dilation * (kernel - 1) / 2).dilation(dilation));
}

}  // namespace

SpeechToFaceImpl::SpeechToFaceImpl(int64_t feature_dims, int64_t hidden, int64_t face_dims, int64_t num_speakers,
                                   double dropout)
    : dropout_(dropout) {
  input_norm_ = register_module("input_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({feature_dims})));
  input_ = register_module("input", Conv(feature_dims, hidden, kInputKernel));
  speaker_embedding_ = register_module("speaker_embedding", torch::nn::Embedding(num_speakers, hidden));
  dilated_ = register_module("dilated", torch::nn::ModuleList());
  pointwise_ = register_module("pointwise", torch::nn::ModuleList());
  for (int64_t dilation : kDilations) {
    dilated_->push_back(Conv(hidden, hidden, 3, dilation));
    pointwise_->push_back(Conv(hidden, hidden, 1));
  }
  output_ = register_module("output", Conv(hidden, face_dims, 1));
  torch::NoGradGuard no_grad;
  // Start at the mean face (normalised zero) and with small speaker offsets.
  output_->weight.mul_(0.1);
  output_->bias.zero_();
  speaker_embedding_->weight.mul_(0.1);
}

torch::Tensor SpeechToFaceImpl::forward(const torch::Tensor& frame_features, const torch::Tensor& speaker) {
  auto x = input_(input_norm_(frame_features).transpose(1, 2));
  x = x + speaker_embedding_(speaker).unsqueeze(-1);
  for (size_t i = 0; i < dilated_->size(); ++i) {
    auto y = dilated_[i]->as<torch::nn::Conv1d>()->forward(torch::gelu(x));
    y = pointwise_[i]->as<torch::nn::Conv1d>()->forward(torch::gelu(y));
    x = x + torch::dropout(y, dropout_, is_training());
  }
  return output_(torch::gelu(x)).transpose(1, 2);
}

}  // namespace persona::model::nn
