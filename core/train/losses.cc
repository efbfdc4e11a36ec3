#include "core/train/losses.h"

#include <cmath>

#include "core/motion/smplx_layout.h"

namespace persona::train {
namespace {

namespace F = torch::nn::functional;

constexpr double kGeodesicEps = 1e-7;
constexpr double kRandomCodeShare = 0.1;  // MoMask: of the chosen, 10% random codes ...
constexpr double kMaskShare = 0.88;       // ... then 88% of the rest [MASK].

// Feature dims of the 53 modelled rotations (joint order of the layout) and
// of everything else (translation features, expressions).
struct FeatureSplit {
  std::vector<int64_t> rotation;
  std::vector<int64_t> other;
};

const FeatureSplit& Split() {
  static const FeatureSplit* const split = [] {
    auto* result = new FeatureSplit;
    std::vector<bool> is_rotation(motion::kFrameFeatureDims, false);
    for (int joint = 0; joint < motion::kNumJoints; ++joint) {
      const int offset = motion::smplx_internal::kJointFeatureOffsets.offset[joint];
      if (offset < 0) continue;
      for (int d = 0; d < motion::kRot6dDims; ++d) {
        result->rotation.push_back(offset + d);
        is_rotation[offset + d] = true;
      }
    }
    for (int d = 0; d < motion::kFrameFeatureDims; ++d) {
      if (!is_rotation[d]) result->other.push_back(d);
    }
    return result;
  }();
  return *split;
}

torch::Tensor IndexTensor(const std::vector<int64_t>& values, const torch::Device& device) {
  return torch::tensor(values, torch::kLong).to(device);
}

}  // namespace

torch::Tensor Rot6dToMatrix(const torch::Tensor& rot6d) {
  auto a1 = rot6d.narrow(-1, 0, 3);
  auto a2 = rot6d.narrow(-1, 3, 3);
  auto b1 = F::normalize(a1, F::NormalizeFuncOptions().dim(-1).eps(1e-8));
  auto b2 = a2 - (b1 * a2).sum(-1, true) * b1;
  b2 = F::normalize(b2, F::NormalizeFuncOptions().dim(-1).eps(1e-8));
  auto b3 = torch::cross(b1, b2, -1);
  return torch::stack({b1, b2, b3}, -2);
}

torch::Tensor GeodesicAngle(const torch::Tensor& a, const torch::Tensor& b) {
  // tr(A^T B) = sum of the elementwise product.
  auto trace = (a * b).sum({-2, -1});
  auto cosine = ((trace - 1.0) / 2.0).clamp(-1.0 + kGeodesicEps, 1.0 - kGeodesicEps);
  return torch::acos(cosine);
}

namespace {

// Per sample and feature dimension (B, 421): 1 where the sample's source
// captured the dimension's part. `part_known` is (B, kNumBodyParts).
torch::Tensor FeatureWeights(const torch::Tensor& part_known) {
  std::vector<torch::Tensor> columns;
  for (motion::BodyPart part : motion::kAllBodyParts) {
    columns.push_back(part_known.select(1, static_cast<int>(part)).unsqueeze(1).expand(
        {part_known.size(0), motion::PartDims(part)}));
  }
  return torch::cat(columns, 1);  // Parts are laid out in kAllBodyParts order.
}

// The mean of x (B, T, D) weighted per sample and dimension by w (B, D);
// 0 (with a gradient path) where nothing is weighted.
torch::Tensor WeightedMean(const torch::Tensor& x, const torch::Tensor& w) {
  auto total = w.sum() * static_cast<double>(x.size(1));
  return (x * w.unsqueeze(1)).sum() / total.clamp_min(1.0);
}

}  // namespace

ReconstructionLosses ComputeReconstructionLosses(const torch::Tensor& predicted, const torch::Tensor& target,
                                                 const torch::Tensor& mean, const torch::Tensor& std,
                                                 const torch::Tensor& part_known) {
  const FeatureSplit& split = Split();
  const auto device = predicted.device();
  auto rotation_index = IndexTensor(split.rotation, device);
  auto other_index = IndexTensor(split.other, device);
  auto raw_predicted = predicted * std + mean;
  auto raw_target = target * std + mean;
  auto rot_predicted = raw_predicted.index_select(-1, rotation_index);
  auto rot_target = raw_target.index_select(-1, rotation_index);
  auto other_predicted = predicted.index_select(-1, other_index);
  auto other_target = target.index_select(-1, other_index);

  auto shape = rot_predicted.sizes().vec();
  shape.back() = -1;
  shape.push_back(motion::kRot6dDims);
  auto angles = GeodesicAngle(Rot6dToMatrix(rot_predicted.view(shape)), Rot6dToMatrix(rot_target.view(shape)));
  auto space_predicted = torch::cat({rot_predicted, other_predicted}, -1);
  auto space_target = torch::cat({rot_target, other_target}, -1);
  const int64_t frames = predicted.size(1);
  auto velocity_predicted = space_predicted.narrow(1, 1, frames - 1) - space_predicted.narrow(1, 0, frames - 1);
  auto velocity_target = space_target.narrow(1, 1, frames - 1) - space_target.narrow(1, 0, frames - 1);
  auto acceleration_predicted = velocity_predicted.narrow(1, 1, frames - 2) - velocity_predicted.narrow(1, 0, frames - 2);
  auto acceleration_target = velocity_target.narrow(1, 1, frames - 2) - velocity_target.narrow(1, 0, frames - 2);
  ReconstructionLosses losses;
  if (!part_known.defined() || part_known.min().item<float>() > 0.5f) {
    // Every part known: plain means (the numbers of runs before masks).
    losses.geodesic = angles.mean();
    losses.l1_other = F::l1_loss(other_predicted, other_target);
    losses.velocity = F::l1_loss(velocity_predicted, velocity_target);
    losses.acceleration = F::l1_loss(acceleration_predicted, acceleration_target);
    return losses;
  }
  auto weights = FeatureWeights(part_known.to(predicted.dtype()));
  auto rotation_weights = weights.index_select(1, rotation_index);
  auto other_weights = weights.index_select(1, other_index);
  // One weight per joint: its rot6d dims share a part.
  auto joint_weights = rotation_weights.view({weights.size(0), -1, motion::kRot6dDims}).select(2, 0);
  auto space_weights = torch::cat({rotation_weights, other_weights}, 1);
  losses.geodesic = WeightedMean(angles, joint_weights);
  losses.l1_other = WeightedMean((other_predicted - other_target).abs(), other_weights);
  losses.velocity = WeightedMean((velocity_predicted - velocity_target).abs(), space_weights);
  losses.acceleration = WeightedMean((acceleration_predicted - acceleration_target).abs(), space_weights);
  return losses;
}

torch::Tensor SemanticLoss(const torch::Tensor& logits, const torch::Tensor& targets, const torch::Tensor& valid) {
  auto weight = valid.unsqueeze(-1).to(logits.dtype()).expand_as(logits);
  const auto count = weight.sum();
  if (count.item<double>() == 0.0) return {};
  auto per_entry = F::binary_cross_entropy_with_logits(
      logits, targets, F::BinaryCrossEntropyWithLogitsFuncOptions().reduction(torch::kNone));
  return (per_entry * weight).sum() / count;
}

torch::Tensor StyleContrastiveLoss(const std::vector<torch::Tensor>& style_latents,
                                   const torch::Tensor& all_speakers, double temperature,
                                   const std::vector<torch::Tensor>& valid) {
  torch::Tensor total;
  int parts = 0;
  for (size_t p = 0; p < style_latents.size(); ++p) {
    torch::Tensor latent = style_latents[p], speakers = all_speakers;
    if (p < valid.size() && valid[p].defined()) {
      auto rows = valid[p].nonzero().squeeze(1);
      latent = latent.index_select(0, rows);
      speakers = speakers.index_select(0, rows);
    }
    const int64_t batch = speakers.size(0);
    auto same = speakers.unsqueeze(0).eq(speakers.unsqueeze(1));
    auto eye = torch::eye(batch, torch::TensorOptions().dtype(torch::kBool).device(speakers.device()));
    auto positive = same.logical_and(eye.logical_not());
    auto negative = same.logical_not();
    if (batch < 2 || !positive.any().item<bool>() || !negative.any().item<bool>()) continue;
    ++parts;
    auto pooled = F::normalize(latent.mean(1), F::NormalizeFuncOptions().dim(-1).eps(1e-8));
    auto similarity = torch::matmul(pooled, pooled.t()) / temperature;
    // The denominator runs over k != i.
    similarity = similarity.masked_fill(eye, -INFINITY);
    auto log_prob = torch::log_softmax(similarity, 1);
    auto loss = -log_prob.masked_select(positive).mean();
    total = total.defined() ? total + loss : loss;
  }
  if (parts == 0) return {};
  return total / static_cast<double>(parts);
}

torch::Tensor PhonemeLoss(const torch::Tensor& logits, const torch::Tensor& phones) {
  if (!phones.ge(0).any().item<bool>()) return {};
  return F::cross_entropy(logits.reshape({-1, logits.size(-1)}), phones.reshape({-1}),
                          F::CrossEntropyFuncOptions().ignore_index(-1));
}

MaskedInput SemanticAwareMask(const torch::Tensor& ids, const torch::Tensor& semantic_score, int64_t mask_id,
                              int64_t num_codes, double random_share, at::Generator& generator,
                              double continuation_share) {
  const int64_t batch = ids.size(0), tokens = ids.size(1);
  const auto cpu = torch::TensorOptions().dtype(torch::kFloat32);
  auto t = torch::rand({batch}, generator, cpu);
  auto counts = torch::round(torch::cos(t * (M_PI / 2.0)) * static_cast<double>(tokens))
                    .clamp(1, static_cast<double>(tokens))
                    .to(torch::kLong);
  auto random_counts = torch::round(counts.to(torch::kFloat32) * random_share).to(torch::kLong);
  auto random_draw = torch::rand({batch, tokens}, generator, cpu);
  auto tie_break = torch::rand({batch, tokens}, generator, cpu);
  auto corrupt_draw = torch::rand({batch, tokens}, generator, cpu);
  auto mask_draw = torch::rand({batch, tokens}, generator, cpu);
  auto random_codes = torch::randint(0, num_codes, {batch, tokens}, generator, cpu.dtype(torch::kLong));

  auto score = semantic_score.to(torch::kCPU, torch::kFloat32);
  // Uniform picks: the smallest random draws.
  auto random_rank = random_draw.argsort(int64_t{1}).argsort(int64_t{1});
  auto forced = random_rank.lt(random_counts.unsqueeze(1));
  // Priority picks among the rest: highest P = -score (1 - t) first; the
  // tie-break is far below any priority difference that matters.
  auto priority = -score * (1.0 - t).unsqueeze(1) + 1e-6 * tie_break;
  priority = priority.masked_fill(forced, -INFINITY);
  auto priority_rank = (-priority).argsort(int64_t{1}).argsort(int64_t{1});
  auto chosen = forced.logical_or(priority_rank.lt((counts - random_counts).unsqueeze(1)));
  if (continuation_share > 0 && tokens > 1) {
    auto continues = torch::rand({batch}, generator, cpu).lt(continuation_share);
    auto prefix = torch::randint(1, tokens, {batch}, generator, cpu.dtype(torch::kLong));
    auto after_prefix = torch::arange(tokens, cpu.dtype(torch::kLong)).unsqueeze(0).ge(prefix.unsqueeze(1));
    chosen = torch::where(continues.unsqueeze(1), after_prefix, chosen);
  }

  auto input = ids.to(torch::kCPU).clone();
  auto use_random = chosen.logical_and(corrupt_draw.lt(kRandomCodeShare));
  auto use_mask = chosen.logical_and(use_random.logical_not()).logical_and(mask_draw.lt(kMaskShare));
  input = torch::where(use_random, random_codes, input);
  input = input.masked_fill(use_mask, mask_id);
  MaskedInput result;
  result.input_ids = input.to(ids.device());
  result.is_target = chosen.to(ids.device());
  return result;
}

torch::Tensor CumulativeStyleInput(const torch::Tensor& content_embedding,
                                   const std::vector<torch::Tensor>& layer_embeddings, const torch::Tensor& layers) {
  auto sum = content_embedding;
  for (size_t l = 0; l < layer_embeddings.size(); ++l) {
    auto below = layers.gt(static_cast<int64_t>(l)).view({-1, 1, 1}).to(content_embedding.dtype());
    sum = sum + layer_embeddings[l] * below;
  }
  return sum;
}

TokenLoss MaskedTokenLoss(const torch::Tensor& logits, const torch::Tensor& targets, const torch::Tensor& is_target) {
  TokenLoss result;
  if (!is_target.any().item<bool>()) {
    // Nothing to learn here (e.g. a batch whose part no source captured).
    result.loss = logits.sum() * 0.0;
    return result;
  }
  auto labels = targets.masked_fill(is_target.logical_not(), -1);
  result.loss = F::cross_entropy(logits.reshape({-1, logits.size(-1)}), labels.reshape({-1}),
                                 F::CrossEntropyFuncOptions().ignore_index(-1));
  torch::NoGradGuard no_grad;
  auto correct = logits.argmax(-1).eq(targets).logical_and(is_target).sum().item<double>();
  result.accuracy = correct / std::max(1.0, is_target.sum().item<double>());
  return result;
}

}  // namespace persona::train
