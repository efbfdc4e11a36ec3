// Inference algorithms of PersonaGest over a PersonaNet (libtorch):
// iterative masked decoding of content tokens with semantic-aware remasking
// and classifier-free guidance, the Style Residual Transformer cascade, and
// decoding tokens back to motion features. Every sample of a batch carries
// its own seed and decoding settings (step count, guidance, temperature,
// top-k filter, re-masking, SMoC sampling, smoothing): windows of different
// profiles share one call and its forward passes, a sample's rows leave the
// content loop once its own steps are done, and its noise is drawn on the
// device by CounterNoise at draws fixed by the step or style layer, so a
// batched call equals per-sample calls.
//
// Include only from core/model and core/train sources. Not thread-safe: the
// caller owns the PersonaNet and runs under torch::InferenceMode.
#ifndef PERSONA_CORE_MODEL_GENERATION_H_
#define PERSONA_CORE_MODEL_GENERATION_H_

#include <torch/torch.h>

#include <functional>
#include <memory>
#include <vector>

#include "core/model/model_config.h"
#include "core/model/nn/persona_net.h"

namespace persona::model {

// One batch of windows, all tensors on the model's device.
struct GenerationBatch {
  torch::Tensor frame_features;  // (B, W, audio feature dims)
  torch::Tensor mel;             // (B, M, 80) for the Whisper encoder, else undefined
  torch::Tensor word_ids;        // (B, W) hashed word ids, or undefined (no text)
  torch::Tensor speaker;         // (B) long
  // (parts, B, speakers) float: each part's CMT speaker condition as a mix of
  // speaker embeddings (a style reference's nearest speakers for the parts it
  // drives); undefined = one-hot rows of `speaker` for every part.
  torch::Tensor cmt_speaker_weights;
  torch::Tensor global_style;    // (B, 3, srt latent)
  torch::Tensor has_style;       // (B) bool; false = unconditional style
  std::vector<torch::Tensor> locked_tokens;  // per part (B, T') long, -1 = free
  // Per styled part (B, T', style layers) long, -1 = free; empty = none.
  std::vector<torch::Tensor> locked_style_tokens;
  // Each sample's seed; its noise is CounterNoise's, keyed by (seed, draw),
  // so a batched call equals per-sample calls.
  std::vector<uint64_t> seeds;
  // Each sample's decoding settings (ValidateDecoding's).
  std::vector<DecodingOptions> params;
  // Called before every content step but the first and before every style
  // layer (GestureModel::GenerateWindows' between_steps); unset = never.
  std::function<void()> between_steps;
};

// Content step s draws its noise at draws 2s and 2s + 1, and style layer l
// at kStyleNoiseDraw + l, whatever the step counts of a batch's samples
// (at most kMaxDecodingSteps, ValidateDecoding).
inline constexpr int64_t kStyleNoiseDraw = 2 * int64_t{kMaxDecodingSteps};

struct GenerationTimings {
  double speech_seconds = 0;
  double cmt_seconds = 0;
  double srt_seconds = 0;
  double decode_seconds = 0;
};

struct GenerationResult {
  std::vector<torch::Tensor> content_tokens;  // per part (B, T') long
  std::vector<torch::Tensor> style_tokens;    // per styled part (B, T', style layers)
  torch::Tensor features;                     // (B, W, 421), denormalised
  torch::Tensor semantic_scores;              // (B, T') in [0, 1]
  GenerationTimings timings;
};

namespace nn {
class GroupedContentTransformer;
class GroupedStyleTransformer;
}  // namespace nn

// Generates windows with a PersonaNet's weights stacked for grouped
// execution of the per-part transformers (nn/grouped.h). Build once per
// net and reuse: the stacking copies the transformer weights. Rebuild after
// the net's weights change. Generate only reads the weights, so concurrent
// calls (on disjoint batches, as TorchGestureModel makes on CPU) are safe.
class WindowGenerator {
 public:
  explicit WindowGenerator(nn::PersonaNet net);
  ~WindowGenerator();
  GenerationResult Generate(const GenerationBatch& batch);

 private:
  // Tests watch the decoding steps through it
  // (tests/core/model/window_generator_test_peer.h).
  friend class WindowGeneratorTestPeer;

  // Called before each CMT forward: part, step, the ids fed in (masked
  // positions hold the mask id) and the mask chosen for this step (B, T').
  using DecodeObserver =
      std::function<void(int part, int step, const torch::Tensor& ids, const torch::Tensor& is_mask)>;
  GenerationResult Generate(const GenerationBatch& batch, const DecodeObserver& observer);

  nn::PersonaNet net_;
  std::unique_ptr<nn::GroupedContentTransformer> cmt_;
  std::unique_ptr<nn::GroupedStyleTransformer> srt_;
};

// ---- Pieces, exposed for tests and training diagnostics.

// Per sample: uncond + scale[b] * (cond - uncond), and exactly cond where
// scale[b] is 1. conditional/unconditional (P, B, ...), scale (B) float.
torch::Tensor GuidanceMix(const torch::Tensor& conditional, const torch::Tensor& unconditional,
                          const torch::Tensor& scale);

// CMT logits (P, B, T, V) with classifier-free guidance at each sample's
// scale (B) float: conditional and unconditional rows in one batched
// forward (a single conditional pass when every scale is 1).
// speaker_weights (P, B, speakers) as GenerationBatch's.
torch::Tensor GuidedContentLogits(const nn::GroupedContentTransformer& cmt, const torch::Tensor& ids,
                                  const torch::Tensor& speech, const torch::Tensor& speaker_weights,
                                  const torch::Tensor& scale, bool every_scale_is_one);

// One-hot speaker weights (parts, B, num_speakers) float for speaker ids (B).
torch::Tensor OneHotSpeakerWeights(const torch::Tensor& speaker, int64_t num_speakers, int64_t parts);

// Number of tokens re-masked at `step` of `steps` for `free_tokens`
// unlocked tokens: round(cos(pi/2 * t) * free), at least 1, t = step/(steps-1)
// (0 for a single step, which decodes every free token).
int64_t MaskedCount(int step, int steps, int64_t free_tokens);

// How many logits a top-k filter keeps of `vocabulary`: ceil((1 - filter) V), at least 1.
int64_t TopKKept(double filter, int64_t vocabulary);

// Draws one token per row of logits (P, B, T, V) from each sample's top
// keep[b] logits at its temperature[b] (Gumbel-max): keep (B) long,
// temperature (B) float, `uniform` (P, B, K, T) with K >= every keep[b]
// (rank-major, so a sample's draw does not depend on K).
torch::Tensor SampleFromTopK(const torch::Tensor& logits, const torch::Tensor& keep, const torch::Tensor& temperature,
                             const torch::Tensor& uniform);

// With DecodingOptions::smoc_sampling, the codes each part's CMT may draw
// (P, B, T', codes) bool: for the body parts the union of the SMoC regions
// psi's logits (B, T', K) route each token to, for the face every code.
torch::Tensor AllowedContentCodes(nn::RvqVaeImpl& rvq, const torch::Tensor& semantic_logits);

// Normalised semantic score in [0, 1] from psi's logits (B, T', K):
// (max softmax - 1/K) / (1 - 1/K). Low = semantically ambiguous.
torch::Tensor SemanticScore(const torch::Tensor& semantic_logits);

// The length, in tokens, of the style prefixes the global style token is
// taken over outside training: the middle of the 25-50 % of a window the SRT
// is trained with, so the token sees familiar lengths and positions.
int64_t StyleChunkTokens(const ModelConfig& config);

// How a style reference is encoded (TorchStyleEncoding, a slice at a time):
// its global style tokens, per styled part, are the mean of the global
// style token of each StyleChunkTokens-long chunk of the clip's style tokens
// (one shorter chunk for a clip shorter than that), as each speaker's
// default style is the mean over its training windows. A token of the
// motion encoder sees MotionEncoderContextFrames either side (a multiple of
// the downsampling, with a token to spare): a slice tokenised with that much
// context gives the whole clip's tokens.
int64_t MotionEncoderContextFrames(const ModelConfig& config);
// The sum over `chunks` chunks of `chunk` tokens, from token `first_token`
// of `indices` (Tokenize's, per part), of each styled part's global style
// token: (3, srt latent), float.
torch::Tensor SumChunkGlobalStyles(nn::PersonaNet& net, const std::vector<torch::Tensor>& indices,
                                   int64_t first_token, int64_t chunks, int64_t chunk);

// `features` (B, W, 421) with the body parts (everything before the face)
// smoothed along time by a Gaussian of `sigma_frames` (edges replicated);
// unchanged for sigma 0 (DecodingOptions::smoothing_frames).
torch::Tensor SmoothBody(const torch::Tensor& features, double sigma_frames);

// The mean over time of normalised features (B, T, 421), restricted to
// the dims of `parts` (per styled part, motion::BodyPart order): (B, dims).
torch::Tensor MeanPoseOfParts(nn::PersonaNet& net, const torch::Tensor& normalized_features,
                              const std::vector<bool>& parts);

// How much a reference clip resembles each known speaker: weights
// (speakers) summing to 1, a softmax of minus the squared distance between
// the reference's descriptor (D) and each speaker's (speakers, D), in units
// of `temperature` times the median squared distance from a known speaker
// to its nearest other one (so it is scale-free). Speakers not `known`
// get 0. The descriptor the model uses is the mean pose of the parts a
// reference drives (MeanPoseOfParts) against each speaker's mean training
// pose: posture tells the six training speakers apart where their global
// style tokens barely do (docs/model.md, "Style from a reference"). Needs
// at least one known speaker.
torch::Tensor ReferenceSpeakerWeights(const torch::Tensor& reference, const torch::Tensor& speakers,
                                      const std::vector<bool>& known, double temperature);

// How sharply a reference picks its nearest known speakers: a reference
// nearer to one speaker than to another by the typical squared gap between
// neighbouring speakers weighs it e^4 (55) times more, by a tenth of that
// gap 1.5 times: decisive for a clip of a known person, a blend for
// someone between them.
inline constexpr double kReferenceSpeakerTemperature = 0.25;

// The model's judgement of whom a reference clip (normalised features
// (1, T, 421)) resembles over `parts`: ReferenceSpeakerWeights of its
// MeanPoseOfParts against each speaker's mean training pose
// (speaker_rest_pose), at kReferenceSpeakerTemperature. (speakers) on CPU.
torch::Tensor ResembledSpeakers(nn::PersonaNet& net, const torch::Tensor& normalized_features,
                                const std::vector<bool>& parts, const std::vector<bool>& known);

// Motion features (B, W, 421), denormalised, from tokens.
torch::Tensor DecodeTokens(nn::PersonaNet& net, const std::vector<torch::Tensor>& content_tokens,
                           const std::vector<torch::Tensor>& style_tokens, const torch::Tensor& speech);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_GENERATION_H_
