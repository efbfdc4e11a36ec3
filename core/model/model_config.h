// ModelConfig: every size and constant of the PersonaGest networks, and the
// generation defaults. Two presets: "paper" (the sizes of the paper's
// Appendix B) and "small" (the shipped default, a <= 16 MB checkpoint that
// runs a window well faster than real time on one CPU core).
//
// Plain value types, serialised to the config.json beside every checkpoint.
// Torch-free, so the engine and server can read a model's shape.
#ifndef PERSONA_CORE_MODEL_MODEL_CONFIG_H_
#define PERSONA_CORE_MODEL_MODEL_CONFIG_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace persona::model {

// Stage 1: semantic-guided RVQ-VAE, one per body part.
struct RvqConfig {
  int width = 512;            // Channels of the 1D conv encoder/decoder.
  int depth = 3;              // Residual blocks per resolution.
  int dilation_growth = 3;    // Dilations 9, 3, 1 (MoMask's reversed order).
  int down_t = 2;             // Two stride-2 stages: T' = T / 4.
  int code_dim = 128;         // Latent and codebook vector size (D).
  int num_codes = 512;        // Entries per codebook.
  int num_quantizers = 8;     // 1 content + 7 style layers (face: 1).
  int num_semantic_regions = 5;  // SMoC regions K.
  int active_regions = 2;     // Top-k regions searched per token.
  float ema_decay = 0.99f;
  float quantize_dropout_prob = 0.2f;
  float gumbel_tau0 = 0.5f;   // Training temperature before intensity scaling.
  float kappa = 1.0f;         // tau = tau0 * exp(-kappa * intensity).
  int msaf_heads = 4;
  int cpa_layers = 1;
  int cpa_heads = 4;
  int phoneme_hidden = 128;
  int num_phonemes = 71;
  int num_semantic_classes = 5;
  float dropout = 0.2f;       // In the residual conv blocks.
  // The decoder's x2 upsampling: "nearest" (MoMask) repeats each latent,
  // a staircase at the token rate (7.5 Hz) the convolutions must learn to
  // smooth away; "linear" interpolates between neighbouring latents.
  std::string upsample = "nearest";

  // Entries per SMoC region: floor(num_codes / num_semantic_regions); the
  // remaining num_codes - K * region_size entries are never used for content.
  int region_size() const { return num_codes / num_semantic_regions; }
  int num_style_layers() const { return num_quantizers - 1; }
};

// Content Masked Transformer and Style Residual Transformer sizes.
struct TransformerConfig {
  int latent_dim = 384;
  int num_layers = 8;
  int num_heads = 6;
  int ff_dim = 1024;
  float dropout = 0.2f;
};

// Speech encoder behind the CMT condition and the stage-1 audio features.
struct SpeechEncoderConfig {
  // "default": trainable conv encoder over the data layer's 30 fps log-mel +
  // onset + RMS features. "whisper_base": OpenAI Whisper-base encoder over the
  // 100 Hz log-mel; weights converted by the operator (docs/checkpoint.md).
  std::string kind = "default";
  int hidden = 256;           // Default encoder channels.
  // Whisper-base encoder sizes (fixed by the pretrained weights).
  int whisper_state = 512;
  int whisper_heads = 8;
  int whisper_layers = 6;
  int whisper_max_positions = 1500;
};

// How windows are decoded (Appendix B defaults). The config holds the
// model's defaults; streaming profiles copy and adjust them per window.
// The most decoding steps DecodingOptions::steps may ask for.
inline constexpr int kMaxDecodingSteps = 64;

struct DecodingOptions {
  int steps = 18;  // 1..kMaxDecodingSteps
  float cmt_cfg_scale = 4.0f;
  float srt_cfg_scale = 3.0f;
  float topk_filter = 0.9f;   // Keep the top ceil((1 - f) * num_codes) logits.
  float temperature = 1.0f;
  float remask_alpha = 0.6f;  // Weight of the semantic score.
  float remask_beta = 0.4f;   // Weight of the prediction confidence.
  float remask_random = 0.2f; // r: share of re-masked tokens chosen at random.
  // 1: the body parts' CMTs draw only codes of the SMoC regions psi routes
  // the window's speech to (the codes the RVQ-VAE could have chosen for
  // it; the training targets always are). 0: any code (the paper).
  int smoc_sampling = 0;
  // Standard deviation (frames) of a Gaussian applied along time to each
  // decoded window's body features (not the face), 0 = none. The conv
  // decoder leaves a wobble at the content-token rate (7.5 Hz) that real
  // motion lacks (under 2 % of its wrist velocity power lies above 3 Hz):
  // sigma 1 keeps 92 % of a 2 Hz movement and 29 % of 7.5 Hz.
  float smoothing_frames = 0.0f;

  bool operator==(const DecodingOptions& other) const;
  bool operator!=(const DecodingOptions& other) const { return !(*this == other); }
};

struct SpeakerEntry {
  std::string id;    // BEAT2 speaker number as text, e.g. "2".
  std::string name;  // e.g. "scott".
  bool has_default_style = false;
};

struct ModelConfig {
  std::string name = "persona-small";
  std::string preset = "small";  // "small" or "paper".
  RvqConfig rvq;
  TransformerConfig cmt;
  TransformerConfig srt;
  SpeechEncoderConfig speech;
  DecodingOptions generation;
  int window_frames = 128;       // W: motion frames per window.
  int text_buckets = 4096;       // Hashed word vocabulary (0 = no word).
  std::vector<SpeakerEntry> speakers;
  std::string default_speaker_id;
  float cmt_cond_drop_prob = 0.2f;   // CFG dropout in training.
  float srt_cond_drop_prob = 0.1f;
  // The speech features the CMTs attend to. kCmtSpeechRvqEncoder: the
  // RVQ-VAE's e_a, frozen in stage 2 (the paper's arrangement, where e_a is
  // a pretrained Whisper). kCmtSpeechOwnEncoder: a conv encoder over the
  // 30 fps features of its own, trained with the CMTs in stage 2, for when
  // e_a is the default encoder, whose only training signal is stage 1's
  // gated MSAF residual (docs/training.md, "Stage 2: CMT and SRT").
  // config.json files without the key predate the choice: rvq_encoder.
  std::string cmt_speech = "rvq_encoder";
  // Dropout on the own encoder's features in training: with the default
  // model's 30-40 s of speech it memorises the training audio without it
  // (docs/training.md).
  float cmt_speech_dropout = 0.3f;
  int cmt_speech_hidden = 32;  // Its conv channels.
  // Where generated faces (jaw + expressions) come from. kFacePathTokens:
  // the face CMT's tokens through the RVQ-VAE's face decoder (the paper).
  // kFacePathSpeech: a regressor from the 30 fps speech features to the
  // face, trained in stage 2 on the real jaw and expressions (lip sync at
  // frame rate, a mouth that closes in silence; docs/model.md). The face
  // tokens still inform the body through CPA either way. config.json files
  // without the key predate it: tokens.
  std::string face_path = "tokens";
  int face_path_hidden = 64;         // Its conv channels.
  float face_path_dropout = 0.2f;    // On its hidden features in training.

  int tokens_per_window() const { return window_frames >> rvq.down_t; }
  int downsample_factor() const { return 1 << rvq.down_t; }
  int num_speakers() const { return static_cast<int>(speakers.size()); }
  // Index of `speaker_id` in `speakers`, or -1.
  int SpeakerIndex(const std::string& speaker_id) const;
};

inline constexpr char kCmtSpeechRvqEncoder[] = "rvq_encoder";
inline constexpr char kCmtSpeechOwnEncoder[] = "own_encoder";
inline constexpr char kFacePathTokens[] = "tokens";
inline constexpr char kFacePathSpeech[] = "speech";

// Presets. Both carry one placeholder speaker until training sets the list.
ModelConfig PaperConfig();
ModelConfig SmallConfig();
absl::StatusOr<ModelConfig> PresetConfig(const std::string& preset);

// Rejects inconsistent sizes (e.g. heads not dividing widths) with a message
// naming the field.
absl::Status ValidateConfig(const ModelConfig& config);

// Rejects decoding settings outside their ranges, naming the field.
absl::Status ValidateDecoding(const DecodingOptions& decoding);

// Overrides fields of `decoding` from "key=value,key=value" (config.json's
// `generation` keys, e.g. "remask_random=1,steps=12"), then validates.
// INVALID_ARGUMENT naming an unknown key or a bad value; `decoding` is left
// unchanged on error.
absl::Status ApplyDecodingOverrides(absl::string_view spec, DecodingOptions* decoding);

// "steps=18,cmt_cfg_scale=4,...": every setting, in the overrides' syntax.
std::string DecodingToString(const DecodingOptions& decoding);

std::string ConfigToJson(const ModelConfig& config);
absl::StatusOr<ModelConfig> ConfigFromJson(const std::string& json_text);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_MODEL_CONFIG_H_
