#include "core/model/nn/persona_net.h"

#include "absl/strings/match.h"
#include "core/audio/features.h"
#include "core/motion/smplx_layout.h"

namespace persona::model::nn {

PersonaNetImpl::PersonaNetImpl(const ModelConfig& config) : config_(config) {
  for (int part = 0; part < kNumParts; ++part) {
    part_dims_.push_back(motion::PartDims(static_cast<motion::BodyPart>(part)));
  }
  rvq_ = register_module("rvq", RvqVae(config, part_dims_, audio::kFrameFeatureDims));
  const int64_t tokens = config.tokens_per_window();
  // Plain container modules, so parameter names read "cmt.hands.<...>".
  auto cmt_modules = register_module("cmt", std::make_shared<torch::nn::Module>());
  auto srt_modules = register_module("srt", std::make_shared<torch::nn::Module>());
  for (int part = 0; part < kNumParts; ++part) {
    auto cmt = ContentMaskedTransformer(config.cmt, config.rvq.num_codes, config.rvq.code_dim,
                                        config.num_speakers(), tokens);
    cmt_modules->register_module(PartKey(part), cmt);
    cmt_.push_back(cmt);
  }
  for (int part = 0; part < kNumStyledParts; ++part) {
    auto srt = StyleResidualTransformer(config.srt, config.rvq.num_codes,
                                        config.rvq.num_style_layers(), tokens);
    srt_modules->register_module(PartKey(part), srt);
    srt_.push_back(srt);
  }
  if (config.cmt_speech == kCmtSpeechOwnEncoder) {
    cmt_speech_ = register_module(
        "cmt_speech", ConvSpeechEncoder(audio::kFrameFeatureDims, config.cmt_speech_hidden, config.rvq.code_dim,
                                        config.rvq.down_t, config.cmt_speech_dropout));
  }
  if (config.face_path == kFacePathSpeech) {
    speech_face_ = register_module(
        "speech_face", SpeechToFace(audio::kFrameFeatureDims, config.face_path_hidden, motion::kFaceDims,
                                    config.num_speakers(), config.face_path_dropout));
  }
  normalizer_mean = register_buffer("normalizer_mean", torch::zeros({motion::kFrameFeatureDims}));
  normalizer_std = register_buffer("normalizer_std", torch::ones({motion::kFrameFeatureDims}));
  speaker_betas = register_buffer("speaker_betas", torch::zeros({config.num_speakers(), motion::kNumBetas}));
  speaker_rest_pose =
      register_buffer("speaker_rest_pose", torch::zeros({config.num_speakers(), motion::kFrameFeatureDims}));
  default_style = register_buffer(
      "default_style", torch::zeros({config.num_speakers(), kNumStyledParts, config.srt.latent_dim}));
}

torch::Tensor PersonaNetImpl::CmtSpeech(const torch::Tensor& frame_features, const torch::Tensor& rvq_speech) {
  return cmt_speech_ ? cmt_speech_->forward(frame_features) : rvq_speech;
}

torch::Tensor PersonaNetImpl::WithSpeechFace(const torch::Tensor& features, const torch::Tensor& frame_features,
                                             const torch::Tensor& speaker) {
  if (!speech_face_) return features;
  const auto dtype = speech_face_->parameters().front().scalar_type();
  auto face = speech_face_->forward(frame_features.to(dtype), speaker).to(normalizer_std.scalar_type()) *
                  normalizer_std.narrow(0, motion::kFaceOffset, motion::kFaceDims) +
              normalizer_mean.narrow(0, motion::kFaceOffset, motion::kFaceDims);
  return torch::cat({features.narrow(-1, 0, motion::kFaceOffset), face.to(features.dtype())}, -1);
}

std::vector<torch::Tensor> PersonaNetImpl::SplitParts(const torch::Tensor& features) const {
  std::vector<torch::Tensor> parts;
  int64_t offset = 0;
  for (int64_t dims : part_dims_) {
    parts.push_back(features.narrow(-1, offset, dims));
    offset += dims;
  }
  return parts;
}

torch::Tensor PersonaNetImpl::JoinParts(const std::vector<torch::Tensor>& parts) const {
  return torch::cat(parts, -1);
}

torch::Tensor PersonaNetImpl::Normalize(const torch::Tensor& features) const {
  return (features - normalizer_mean) / normalizer_std;
}

torch::Tensor PersonaNetImpl::Denormalize(const torch::Tensor& features) const {
  return features * normalizer_std + normalizer_mean;
}

bool IsTrainingOnlyTensor(const std::string& name) {
  return absl::EndsWith(name, ".code_sum") || absl::EndsWith(name, ".code_count") ||
         absl::EndsWith(name, ".initialized") || absl::StartsWith(name, "rvq.phonemes.");
}

bool IsOptionalTensor(const std::string& name) { return name == "speaker_rest_pose"; }

}  // namespace persona::model::nn
