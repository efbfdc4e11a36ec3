// The training objectives of PersonaGest's two stages (paper section 3,
// Appendix B.2) as libtorch functions, plus the stage-2 input corruption
// (semantic-aware masking). Pure functions of their inputs; randomness
// only through the generator passed in. Include only from core/train.
#ifndef PERSONA_CORE_TRAIN_LOSSES_H_
#define PERSONA_CORE_TRAIN_LOSSES_H_

#include <torch/torch.h>

#include <vector>

namespace persona::train {

// ---- Stage 1: the RVQ-VAE.

// pytorch3d's rot6d -> rotation matrix (rows b1, b2, b3 by Gram-Schmidt),
// differentiable: (..., 6) -> (..., 3, 3). A small epsilon keeps degenerate
// predictions finite.
torch::Tensor Rot6dToMatrix(const torch::Tensor& rot6d);

// Geodesic distance in radians between rotation matrices (..., 3, 3):
// acos((tr(A^T B) - 1) / 2), the cosine clamped to [-1 + eps, 1 - eps] so
// the gradient stays finite (as EMAGE's GeodesicLoss).
torch::Tensor GeodesicAngle(const torch::Tensor& a, const torch::Tensor& b);

// Reconstruction terms on full 421-d frames (B, T, 421), given normalised
// and the normaliser's mean/std (421):
//  * geodesic: mean geodesic angle (rad) over the 53 rotation joints, on the
//    denormalised rot6d;
//  * l1_other: mean L1 over the non-rotation dims (lower's translation
//    features, the 100 expressions), normalised;
//  * velocity: mean L1 between first-order frame differences of the same
//    "loss space" (denormalised rot6d, normalised other dims);
//  * acceleration: the same for second-order differences (not in the
//    paper: it penalises the frame-to-frame wobble a conv decoder adds at
//    the token rate, which the velocity term barely sees).
// `part_known` (B, kNumBodyParts), when given, weights each sample's terms
// by the parts its source captured: a part a clip lacks teaches nothing.
struct ReconstructionLosses {
  torch::Tensor geodesic;
  torch::Tensor l1_other;
  torch::Tensor velocity;
  torch::Tensor acceleration;
};
ReconstructionLosses ComputeReconstructionLosses(const torch::Tensor& predicted, const torch::Tensor& target,
                                                 const torch::Tensor& mean, const torch::Tensor& std,
                                                 const torch::Tensor& part_known = {});

// Multi-label BCE of psi's logits (B, T', K) against multi-hot targets
// (B, T', K), over the tokens where `valid` (B, T') is true. Undefined
// tensor when no token is valid.
torch::Tensor SemanticLoss(const torch::Tensor& logits, const torch::Tensor& targets, const torch::Tensor& valid);

// InfoNCE on the time-pooled style latents (one (B, T', D) tensor per
// styled part, averaged over parts): for every same-speaker pair (i, j),
// -log(exp(s_ij / tau) / sum_{k != i} exp(s_ik / tau)) with cosine
// similarities s. `valid[p]` (B) bool, when given, keeps part p to the
// samples whose source captured it. Parts without a positive and a
// negative pair are skipped; undefined tensor when no part has one (e.g.
// all one speaker).
torch::Tensor StyleContrastiveLoss(const std::vector<torch::Tensor>& style_latents,
                                   const torch::Tensor& speakers, double temperature,
                                   const std::vector<torch::Tensor>& valid = {});

// Cross-entropy of phoneme logits (B, T', C) against per-token phones
// (B, T') with -1 ignored. Undefined tensor when every target is -1.
torch::Tensor PhonemeLoss(const torch::Tensor& logits, const torch::Tensor& phones);

// ---- Stage 2: Content Masked and Style Residual Transformers.

// The corrupted CMT input of one batch (MoMask's training recipe with the
// paper's semantic-aware choice of positions):
//  1. per sample t ~ U(0, 1) and n = clamp(round(T' cos(pi t / 2)), 1, T');
//  2. round(r n) positions uniformly at random, the rest by the priority
//     P_i = -score_i (1 - t): semantically ambiguous tokens first, decaying
//     to uniform as t -> 1 (ties broken at random);
//  3. of the chosen positions 10% get a random code, 88% of the rest
//     [MASK], the remaining ~10.8% keep their code.
// `ids` (B, T') long, `semantic_score` (B, T') in [0, 1].
struct MaskedInput {
  torch::Tensor input_ids;  // (B, T') long.
  torch::Tensor is_target;  // (B, T') bool: the chosen positions (the loss's).
};
// With `continuation_share` > 0 that share of the samples instead chooses
// every position from a uniform L in [1, T') on (a known prefix, the rest
// to predict): how the sliding windows decode, a locked prefix of the
// previous window followed by free tokens, which the scattered choices
// above almost never show (not in the paper; tried for the quality join
// and not adopted: docs/training.md, "Held-out results").
MaskedInput SemanticAwareMask(const torch::Tensor& ids, const torch::Tensor& semantic_score, int64_t mask_id,
                              int64_t num_codes, double random_share, at::Generator& generator,
                              double continuation_share = 0.0);

// Per-sample sum of style-layer embeddings below each sample's target
// layer: layer_embeddings[l] (B, T', d) is layer l's embedding of the
// sample's style ids; layers (B) long. Returns content + sum_{l < layer_b}.
torch::Tensor CumulativeStyleInput(const torch::Tensor& content_embedding,
                                   const std::vector<torch::Tensor>& layer_embeddings, const torch::Tensor& layers);

// Cross-entropy over `is_target` positions and the accuracy of the argmax
// there (for the log); a zero loss (still on the graph) when no position is
// a target.
struct TokenLoss {
  torch::Tensor loss;
  double accuracy = 0.0;
};
TokenLoss MaskedTokenLoss(const torch::Tensor& logits, const torch::Tensor& targets, const torch::Tensor& is_target);

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_LOSSES_H_
