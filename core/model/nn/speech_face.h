// The speech-driven face path (ModelConfig::face_path = "speech"): a 1D
// conv network from the 30 fps speech features to the face part's
// normalised features (jaw rot6d + 100 FLAME expressions) at frame rate.
// Not in the paper, whose face is the face CMT's tokens through the face
// decoder: at 4 frames per token and trained on a minute of speech that
// path does not learn lip sync (docs/model.md). Receptive field: +-17
// frames (0.57 s) around each frame.
//
// libtorch module; not thread-safe.
#ifndef PERSONA_CORE_MODEL_NN_SPEECH_FACE_H_
#define PERSONA_CORE_MODEL_NN_SPEECH_FACE_H_

#include <torch/torch.h>

namespace persona::model::nn {

class SpeechToFaceImpl : public torch::nn::Module {
 public:
  SpeechToFaceImpl(int64_t feature_dims, int64_t hidden, int64_t face_dims, int64_t num_speakers, double dropout);

  // frame_features (B, W, feature_dims), speaker (B) long -> normalised
  // face features (B, W, face_dims).
  torch::Tensor forward(const torch::Tensor& frame_features, const torch::Tensor& speaker);

 private:
  torch::nn::LayerNorm input_norm_{nullptr};
  torch::nn::Conv1d input_{nullptr};
  torch::nn::Embedding speaker_embedding_{nullptr};
  torch::nn::ModuleList dilated_, pointwise_;
  torch::nn::Conv1d output_{nullptr};
  double dropout_;
};
TORCH_MODULE(SpeechToFace);

}  // namespace persona::model::nn

#endif  // PERSONA_CORE_MODEL_NN_SPEECH_FACE_H_
