// The training losses' masks for parts a source did not capture: a clip
// without hands (or a face) must teach nothing about them.
#include "core/train/losses.h"

#include <gtest/gtest.h>

#include <set>

#include <torch/torch.h>

#include "core/motion/smplx_layout.h"

namespace persona::train {
namespace {

constexpr int kHands = static_cast<int>(motion::BodyPart::kHands);

struct Frames {
  torch::Tensor predicted, target, mean, std;
};

// Two windows of random normalised frames, the prediction near the target.
Frames RandomFrames() {
  torch::manual_seed(3);
  Frames f;
  f.target = torch::randn({2, 16, motion::kFrameFeatureDims});
  f.predicted = f.target + 0.1 * torch::randn_like(f.target);
  f.mean = torch::zeros({motion::kFrameFeatureDims});
  f.std = torch::full({motion::kFrameFeatureDims}, 0.3);
  return f;
}

TEST(ReconstructionLossesTest, AllKnownEqualsUnmaskedAndUnknownPartsTeachNothing) {
  Frames f = RandomFrames();
  const ReconstructionLosses plain = ComputeReconstructionLosses(f.predicted, f.target, f.mean, f.std);
  const ReconstructionLosses all_known =
      ComputeReconstructionLosses(f.predicted, f.target, f.mean, f.std, torch::ones({2, motion::kNumBodyParts}));
  EXPECT_FLOAT_EQ(plain.geodesic.item<float>(), all_known.geodesic.item<float>());
  EXPECT_FLOAT_EQ(plain.velocity.item<float>(), all_known.velocity.item<float>());

  // Window 1 lacks hands: wrecking its hands' prediction changes nothing,
  // and no gradient reaches those dims.
  auto known = torch::ones({2, motion::kNumBodyParts});
  known[1][kHands] = 0.0f;
  auto predicted = f.predicted.clone().requires_grad_(true);
  const ReconstructionLosses masked = ComputeReconstructionLosses(predicted, f.target, f.mean, f.std, known);
  auto wrecked = f.predicted.clone();
  wrecked[1].narrow(1, motion::kHandsOffset, motion::kHandsDims).add_(5.0);
  const ReconstructionLosses masked_wrecked = ComputeReconstructionLosses(wrecked, f.target, f.mean, f.std, known);
  EXPECT_FLOAT_EQ(masked.geodesic.item<float>(), masked_wrecked.geodesic.item<float>());
  EXPECT_FLOAT_EQ(masked.velocity.item<float>(), masked_wrecked.velocity.item<float>());
  EXPECT_FLOAT_EQ(masked.acceleration.item<float>(), masked_wrecked.acceleration.item<float>());
  EXPECT_FLOAT_EQ(masked.l1_other.item<float>(), masked_wrecked.l1_other.item<float>());
  (masked.geodesic + masked.velocity + masked.acceleration + masked.l1_other).backward();
  auto grad = predicted.grad();
  EXPECT_EQ(grad[1].narrow(1, motion::kHandsOffset, motion::kHandsDims).abs().max().item<float>(), 0.0f);
  EXPECT_GT(grad[0].narrow(1, motion::kHandsOffset, motion::kHandsDims).abs().max().item<float>(), 0.0f);
  EXPECT_GT(grad[1].narrow(1, motion::kUpperOffset, motion::kUpperDims).abs().max().item<float>(), 0.0f);
  // Unmasked, the wrecked hands do count.
  const ReconstructionLosses plain_wrecked = ComputeReconstructionLosses(wrecked, f.target, f.mean, f.std);
  EXPECT_GT(plain_wrecked.geodesic.item<float>(), plain.geodesic.item<float>() + 0.05f);
}

TEST(StyleContrastiveLossTest, OnlyValidSamplesFormPairs) {
  torch::manual_seed(5);
  const auto speakers = torch::tensor({0, 0, 1, 1}, torch::kLong);
  std::vector<torch::Tensor> latents = {torch::randn({4, 8, 16})};
  auto loss = StyleContrastiveLoss(latents, speakers, 0.1);
  ASSERT_TRUE(loss.defined());
  // Without sample 1, speaker 0 has no positive pair left, speaker 1 still
  // has one: a defined loss that differs.
  auto valid = torch::tensor({true, false, true, true});
  auto partial = StyleContrastiveLoss(latents, speakers, 0.1, {valid});
  ASSERT_TRUE(partial.defined());
  EXPECT_NE(partial.item<float>(), loss.item<float>());
  // Only one speaker's samples valid: no negatives, no loss.
  EXPECT_FALSE(StyleContrastiveLoss(latents, speakers, 0.1, {torch::tensor({true, true, false, false})}).defined());
}

TEST(MaskedTokenLossTest, NoTargetsGiveAFiniteZero) {
  auto logits = torch::randn({2, 4, 10}, torch::requires_grad());
  auto targets = torch::zeros({2, 4}, torch::kLong);
  TokenLoss none = MaskedTokenLoss(logits, targets, torch::zeros({2, 4}, torch::kBool));
  EXPECT_EQ(none.loss.item<float>(), 0.0f);
  none.loss.backward();
  EXPECT_TRUE(torch::isfinite(logits.grad()).all().item<bool>());
}

// The paper's masking: every sample predicts between 1 and T' positions, and
// only chosen positions are corrupted.
TEST(SemanticAwareMaskTest, ChoosesTargetsAndCorruptsOnlyThem) {
  at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(5);
  const int64_t batch = 400, tokens = 32, codes = 64;
  auto ids = torch::randint(0, codes, {batch, tokens}, torch::kLong);
  auto score = torch::rand({batch, tokens});
  MaskedInput masked = SemanticAwareMask(ids, score, codes, codes, 0.2, generator);
  auto counts = masked.is_target.sum(1);
  EXPECT_GE(counts.min().item<int64_t>(), 1);
  EXPECT_LE(counts.max().item<int64_t>(), tokens);
  EXPECT_TRUE(masked.input_ids.masked_select(masked.is_target.logical_not())
                  .equal(ids.masked_select(masked.is_target.logical_not())));
  const double mask_share = masked.input_ids.eq(codes).to(torch::kFloat64).sum().item<double>() /
                            counts.sum().item<double>();
  EXPECT_NEAR(mask_share, 0.9 * 0.88, 0.03);
}

// Continuation masking: a known prefix of random length, every later
// position a target, as a sliding window decodes after its locked prefix.
TEST(SemanticAwareMaskTest, ContinuationSamplesPredictEverythingAfterAKnownPrefix) {
  at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(6);
  const int64_t batch = 300, tokens = 32, codes = 64;
  auto ids = torch::randint(0, codes, {batch, tokens}, torch::kLong);
  auto score = torch::rand({batch, tokens});
  MaskedInput masked = SemanticAwareMask(ids, score, codes, codes, 0.2, generator, /*continuation_share=*/1.0);
  std::set<int64_t> prefixes;
  for (int64_t b = 0; b < batch; ++b) {
    auto row = masked.is_target[b];
    const int64_t prefix = tokens - row.sum().item<int64_t>();
    ASSERT_GE(prefix, 1) << "sample " << b;
    ASSERT_LT(prefix, tokens) << "sample " << b;
    EXPECT_FALSE(row.narrow(0, 0, prefix).any().item<bool>()) << "sample " << b << ": a target inside the prefix";
    EXPECT_TRUE(masked.input_ids[b].narrow(0, 0, prefix).equal(ids[b].narrow(0, 0, prefix)));
    prefixes.insert(prefix);
  }
  EXPECT_GT(prefixes.size(), 20u) << "prefix lengths should cover [1, T')";
  // At a share of 0.3 about 30 % of the samples continue a prefix.
  at::Generator again = at::make_generator<at::CPUGeneratorImpl>(7);
  MaskedInput mixed = SemanticAwareMask(ids, score, codes, codes, 0.2, again, 0.3);
  int64_t suffixes = 0;
  for (int64_t b = 0; b < batch; ++b) {
    auto row = mixed.is_target[b];
    const int64_t prefix = tokens - row.sum().item<int64_t>();
    const bool suffix = prefix >= 1 && !row.narrow(0, 0, prefix).any().item<bool>() &&
                        row.narrow(0, prefix, tokens - prefix).all().item<bool>();
    suffixes += suffix;
  }
  EXPECT_NEAR(static_cast<double>(suffixes) / batch, 0.3, 0.1);
}

}  // namespace
}  // namespace persona::train
