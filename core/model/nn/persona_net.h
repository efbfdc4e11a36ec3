// PersonaNet: the whole PersonaGest model as one libtorch module tree, so
// that one state dict (and one safetensors checkpoint) holds it:
//   rvq.*      stage 1 (RvqVae: encoders, decoders, codebooks, MSAF, CPA,
//              speech encoder, text embedding, psi, phoneme predictor)
//   cmt.<part> Content Masked Transformer per body part (face included)
//   srt.<part> Style Residual Transformer per body part (not face)
//   cmt_speech the CMTs' own speech encoder (only with cmt_speech =
//              own_encoder; trained in stage 2)
//   speech_face the speech-driven face path (only with face_path = speech;
//              trained in stage 2)
//   normalizer.mean / normalizer.std   motion feature statistics (421)
//   default_style                      (speakers, 3, srt latent) global
//                                      style tokens of each speaker's data
//   speaker_betas                      (speakers, 300) SMPL-X shape of each
//                                      speaker (from the training clips)
//   speaker_rest_pose                  (speakers, 421) denormalised features
//                                      each speaker rests in (optional in
//                                      files: older models use the mean)
// Not thread-safe.
#ifndef PERSONA_CORE_MODEL_NN_PERSONA_NET_H_
#define PERSONA_CORE_MODEL_NN_PERSONA_NET_H_

#include <torch/torch.h>

#include <vector>

#include "core/model/model_config.h"
#include "core/model/nn/generators.h"
#include "core/model/nn/rvq_vae.h"
#include "core/model/nn/speech_face.h"

namespace persona::model::nn {

class PersonaNetImpl : public torch::nn::Module {
 public:
  explicit PersonaNetImpl(const ModelConfig& config);

  const ModelConfig& config() const { return config_; }
  RvqVae& rvq() { return rvq_; }
  ContentMaskedTransformer& cmt(int part) { return cmt_[part]; }
  StyleResidualTransformer& srt(int part) { return srt_[part]; }
  // Null unless config().cmt_speech is kCmtSpeechOwnEncoder.
  ConvSpeechEncoder& cmt_speech_encoder() { return cmt_speech_; }
  // Null unless config().face_path is kFacePathSpeech.
  SpeechToFace& speech_face() { return speech_face_; }

  // Denormalised frame features (B, W, 421) with the face part replaced by
  // the speech-driven face path's, when the model has one (else unchanged).
  torch::Tensor WithSpeechFace(const torch::Tensor& features, const torch::Tensor& frame_features,
                               const torch::Tensor& speaker);

  // The speech features the CMTs attend to (B, T', code_dim): their own
  // encoding of the 30 fps `frame_features` (B, W, F), or `rvq_speech`
  // (the RVQ-VAE's e_a) as given.
  torch::Tensor CmtSpeech(const torch::Tensor& frame_features, const torch::Tensor& rvq_speech);

  // Splits normalised frame features (B, T, 421) into the four parts.
  std::vector<torch::Tensor> SplitParts(const torch::Tensor& features) const;
  torch::Tensor JoinParts(const std::vector<torch::Tensor>& parts) const;
  torch::Tensor Normalize(const torch::Tensor& features) const;
  torch::Tensor Denormalize(const torch::Tensor& features) const;

  torch::Tensor normalizer_mean;  // (421)
  torch::Tensor normalizer_std;   // (421)
  torch::Tensor default_style;    // (num_speakers, 3, srt latent)
  torch::Tensor speaker_betas;    // (num_speakers, 300)
  torch::Tensor speaker_rest_pose;  // (num_speakers, 421), denormalised

 private:
  ModelConfig config_;
  std::vector<int64_t> part_dims_;
  RvqVae rvq_{nullptr};
  std::vector<ContentMaskedTransformer> cmt_;
  std::vector<StyleResidualTransformer> srt_;
  ConvSpeechEncoder cmt_speech_{nullptr};
  SpeechToFace speech_face_{nullptr};
};
TORCH_MODULE(PersonaNet);

// True for tensors that only training needs (EMA statistics, the phoneme
// predictor, a training loss head); they are left out of exported models and
// never required when loading one.
bool IsTrainingOnlyTensor(const std::string& name);

// True for tensors a model file may lack because older versions did not
// write them (the loader fills them in; LoadPersonaNet).
bool IsOptionalTensor(const std::string& name);

}  // namespace persona::model::nn

#endif  // PERSONA_CORE_MODEL_NN_PERSONA_NET_H_
