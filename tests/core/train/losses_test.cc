// The training losses' masks for parts a source did not capture: a clip
// without hands (or a face) must teach nothing about them.
#include "core/train/losses.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace persona::train
