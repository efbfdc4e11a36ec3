// The shipped default model listens: on real speech (the BEAT2 fixture
// clips; the bundled synthetic utterance where ../shared is absent) the
// RVQ-VAE's speech features and psi's output change with the speech, SMoC
// routing reaches every region, and the speech-driven face path moves the
// jaw with the voice and closes it in digital silence. A model whose speech
// path decayed to a constant (weights 1e-13, one routing for every input)
// fails every one of these.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <set>

#include "core/audio/audio_file.h"
#include "core/audio/features.h"
#include "core/model/checkpoint.h"
#include "core/model/generation.h"
#include "core/motion/smplx_layout.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::model {
namespace {

using ::persona::testing::IsOk;

// The jaw's opening angle (rad) from its rot6d features (..., 6).
torch::Tensor JawAngle(const torch::Tensor& rot6d) {
  auto a1 = rot6d.narrow(-1, 0, 3), a2 = rot6d.narrow(-1, 3, 3);
  auto b1 = a1 / a1.norm(2, -1, true);
  auto b2 = a2 - (b1 * a2).sum(-1, true) * b1;
  b2 = b2 / b2.norm(2, -1, true);
  auto b3 = torch::cross(b1, b2, -1);
  // trace of [b1; b2; b3]
  auto trace = b1.select(-1, 0) + b2.select(-1, 1) + b3.select(-1, 2);
  return torch::acos(((trace - 1) / 2).clamp(-1, 1));
}

class DefaultModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string model_dir = testing::SourcePath("models/default");
    if (!std::filesystem::exists(model_dir + "/model.safetensors")) GTEST_SKIP() << "no models/default";
    absl::StatusOr<nn::PersonaNet> net = LoadPersonaNetDirectory(model_dir);
    ASSERT_THAT(net, IsOk());
    net_ = *std::move(net);
    net_->eval();
    // Real speech where the fixtures are, else the bundled utterance.
    std::vector<std::string> paths;
    for (const char* clip : {"2_scott_0_1_1.wav", "2_scott_0_2_2.wav"}) {
      if (auto path = testing::Beat2Fixture(clip)) paths.push_back(*path);
    }
    if (paths.empty()) paths.push_back(testing::SourcePath("models/samples/sample_utterance.flac"));
    for (const std::string& path : paths) {
      absl::StatusOr<std::vector<float>> samples = audio::LoadMono16k(path);
      ASSERT_THAT(samples, IsOk());
      audio::StreamingFeatureExtractor extractor;
      extractor.Push(*samples);
      extractor.Finish();
      const audio::FrameFeatures features = extractor.RetainedFeatures();
      const int frames = net_->config().window_frames;
      for (int64_t start = 0; start + frames <= features.num_frames; start += frames) {
        windows_.push_back(torch::from_blob(const_cast<float*>(features.Frame(start)),
                                            {frames, audio::kFrameFeatureDims}, torch::kFloat32)
                               .clone());
      }
      // A digital pause in this recording: every frame at its log-mel floor.
      std::vector<float> pause = extractor.SilenceFeaturesAt(features.num_frames - 1);
      silence_ = torch::tensor(pause).view({1, 1, audio::kFrameFeatureDims}).expand({1, frames, -1}).clone();
    }
    ASSERT_GE(windows_.size(), 4u);
  }

  nn::PersonaNet net_{nullptr};
  std::vector<torch::Tensor> windows_;  // (W, feature dims) of real speech.
  torch::Tensor silence_;               // (1, W, feature dims)
};

TEST_F(DefaultModelTest, SpeechFeaturesAndPsiChangeWithTheSpeechAndRoutingReachesEveryRegion) {
  torch::InferenceMode guard;
  auto& rvq = net_->rvq();
  auto features = torch::stack(windows_);
  auto speech = rvq->EncodeSpeech(features, {});
  auto no_text = [&](const torch::Tensor& e) { return rvq->EncodeText({}, e.size(0), e.size(1)); };
  auto logits = rvq->SemanticLogits(speech, no_text(speech));
  // Across tokens the speech features vary about as much as their size: a
  // decayed encoder's are one constant vector.
  auto flat = speech.reshape({-1, speech.size(-1)});
  const double spread = flat.std(0).mean().item<double>(), size = flat.abs().mean().item<double>();
  EXPECT_GT(spread, 0.2 * size) << "the speech features barely depend on the speech";
  auto probabilities = torch::softmax(logits.reshape({-1, logits.size(-1)}), -1);
  EXPECT_GT(probabilities.std(0).max().item<double>(), 0.02) << "psi says the same for every token";
  // Every region is among a token's top two somewhere in this speech.
  const RvqConfig& c = net_->config().rvq;
  auto top = std::get<1>(logits.reshape({-1, logits.size(-1)}).topk(c.active_regions, -1)).flatten();
  std::set<int64_t> reached;
  for (int64_t i = 0; i < top.numel(); ++i) reached.insert(top[i].item<int64_t>());
  EXPECT_EQ(static_cast<int>(reached.size()), c.num_semantic_regions) << "routing never reaches some regions";
  // A digital pause is not speech to psi either. (Which activity class it
  // picks there is not asserted: the training clips hold no digital silence,
  // and the engine's idle settling, not psi, rests the avatar in a pause.)
  auto pause_speech = rvq->EncodeSpeech(silence_, {});
  auto pause = torch::softmax(rvq->SemanticLogits(pause_speech, no_text(pause_speech)), -1).reshape({-1, c.num_semantic_classes}).mean(0);
  EXPECT_GT((pause - probabilities.mean(0)).abs().sum().item<double>(), 0.1) << "psi reads a pause as speech";
}

TEST_F(DefaultModelTest, TheFacePathOpensTheJawWithTheVoiceAndClosesItInAPause) {
  torch::InferenceMode guard;
  if (!net_->speech_face()) GTEST_SKIP() << "the default model's faces come from tokens";
  auto jaw = [&](const torch::Tensor& features) {
    auto speakers = torch::zeros({features.size(0)}, torch::kLong);
    auto blank = torch::zeros({features.size(0), features.size(1), motion::kFrameFeatureDims});
    return JawAngle(net_->WithSpeechFace(blank, features, speakers).narrow(-1, motion::kJawFeatureOffset,
                                                                            motion::kRot6dDims));
  };
  auto features = torch::stack(windows_);
  auto speaking = jaw(features).flatten();
  auto rms = features.select(-1, audio::kRmsFeature).flatten();
  EXPECT_GT(speaking.std().item<double>(), 0.002) << "the jaw does not move with the speech";
  // Louder frames open the jaw wider on average, and a pause closes it.
  const double loud = speaking.index({rms.gt(rms.quantile(0.8))}).mean().item<double>();
  const double quiet = speaking.index({rms.lt(rms.quantile(0.2))}).mean().item<double>();
  EXPECT_GT(loud, quiet);
  EXPECT_LT(jaw(silence_).narrow(1, 16, 96).mean().item<double>(), loud);
}

}  // namespace
}  // namespace persona::model
