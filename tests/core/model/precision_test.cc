// bf16 inference (--precision=bf16) checked against fp32 on the shipped
// default model and the bundled sample utterance: the speed-up must not
// change what the avatar does.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/audio/audio_file.h"
#include "core/audio/features.h"
#include "core/audio/resampler.h"
#include "core/model/torch_gesture_model.h"
#include "tests/core/model/test_configs.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::model {
namespace {

using ::persona::testing::IsOk;

class PrecisionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string model_dir = persona::testing::SourcePath("models/default");
    if (!std::filesystem::exists(model_dir + "/model.safetensors")) GTEST_SKIP() << "no models/default";
    absl::StatusOr<audio::AudioBuffer> audio =
        audio::ReadAudioFile(persona::testing::SourcePath("models/samples/sample_utterance.flac"));
    ASSERT_THAT(audio, IsOk());
    absl::StatusOr<std::vector<float>> samples =
        audio::Resample(audio::Downmix(*audio), audio->sample_rate_hz, 16000);
    ASSERT_THAT(samples, IsOk());
    absl::StatusOr<audio::FrameFeatures> features = audio::ComputeFeatures(*samples);
    ASSERT_THAT(features, IsOk());
    features_ = *std::move(features);
    for (const char* precision : {"fp32", "bf16"}) {
      absl::StatusOr<std::unique_ptr<GestureModel>> model =
          LoadGestureModel(model_dir, testing::TestLoadOptions(precision));
      ASSERT_THAT(model, IsOk());
      models_.push_back(*std::move(model));
    }
  }

  // Windows at four places in the utterance, each with its own seed.
  std::vector<WindowRequest> Requests(const DecodingOptions& decoding) const {
    const int frames = models_[0]->config().window_frames;
    std::vector<WindowRequest> requests;
    for (int w = 0; w < 4; ++w) {
      const int64_t first = w * (features_.num_frames - frames) / 3;
      WindowRequest request;
      request.audio_features.assign(features_.Frame(first), features_.Frame(first + frames));
      request.decoding = decoding;
      request.seed = 100 + w;
      requests.push_back(std::move(request));
    }
    return requests;
  }

  audio::FrameFeatures features_;
  std::vector<std::unique_ptr<GestureModel>> models_;  // fp32, bf16
};

// How far apart two sets of windows are: the share of equal content tokens,
// and the RMS motion difference relative to the first set's RMS deviation.
struct Distance {
  double token_agreement = 0;
  double motion_relative_error = 0;
};

Distance Compare(const std::vector<WindowResult>& a, const std::vector<WindowResult>& b) {
  int same = 0, total = 0;
  double squared_difference = 0, squared_deviation = 0;
  for (size_t w = 0; w < a.size(); ++w) {
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      const std::vector<int32_t>& x = a[w].content_tokens[part];
      const std::vector<int32_t>& y = b[w].content_tokens[part];
      for (size_t k = 0; k < x.size() && k < y.size(); ++k) same += x[k] == y[k];
      total += static_cast<int>(x.size());
    }
    const std::vector<float>& x = a[w].motion_features;
    const std::vector<float>& y = b[w].motion_features;
    double mean = 0;
    for (float v : x) mean += v;
    mean /= static_cast<double>(x.size());
    for (size_t i = 0; i < x.size() && i < y.size(); ++i) {
      squared_difference += (x[i] - y[i]) * (x[i] - y[i]);
      squared_deviation += (x[i] - mean) * (x[i] - mean);
    }
  }
  return {static_cast<double>(same) / std::max(total, 1), std::sqrt(squared_difference / squared_deviation)};
}

TEST_F(PrecisionTest, Bf16StaysCloseToFp32) {
  // Near-greedy decoding isolates the numerics from sampling noise; what is
  // left of the seed is the random share of the remasking.
  DecodingOptions decoding = models_[0]->config().generation;
  decoding.temperature = 1e-4f;
  const std::vector<WindowRequest> requests = Requests(decoding);
  std::vector<WindowRequest> reseeded = requests;
  for (WindowRequest& request : reseeded) request.seed += 1000;
  absl::StatusOr<std::vector<WindowResult>> fp32 = models_[0]->GenerateWindows(requests, nullptr);
  absl::StatusOr<std::vector<WindowResult>> fp32_reseeded = models_[0]->GenerateWindows(reseeded, nullptr);
  absl::StatusOr<std::vector<WindowResult>> bf16 = models_[1]->GenerateWindows(requests, nullptr);
  ASSERT_THAT(fp32, IsOk());
  ASSERT_THAT(fp32_reseeded, IsOk());
  ASSERT_THAT(bf16, IsOk());
  const Distance precision = Compare(*fp32, *bf16);
  const Distance seed = Compare(*fp32, *fp32_reseeded);
  std::printf("bf16 vs fp32: token agreement %.3f, motion relative RMS error %.3f; "
              "another seed: %.3f, %.3f\n",
              precision.token_agreement, precision.motion_relative_error, seed.token_agreement,
              seed.motion_relative_error);
  // Measured on the default model whose CMTs ignored the speech: 0.91 and
  // 0.19, against 0.65 and 0.52 for another seed; with bf16 logits 0.84 and
  // 0.31, the defect these bounds catch. On the current default model, whose
  // CMTs follow the speech, 0.86 and 0.067, and another seed moves the
  // motion little more (0.82, 0.073): the seed is no longer a yardstick, so
  // the bounds are absolute. The retrained default model (face path,
  // smoothing): 0.81 and 0.058, another seed 0.64 and 0.074; the motion
  // error is what the defect moved most. The six-speaker default model on an
  // AMD EPYC machine (its own bf16 kernels): 0.744 and 0.084, another seed
  // 0.557 and 0.057; agreement depends on the CPU's bf16 kernels. With the
  // grouped transformers' LayerNorms in fp32 and the counter-based noise
  // (2026-12-22, same machine): 0.826 and 0.063, another seed 0.680 and
  // 0.057; the same with bf16 LayerNorms: 0.756 and 0.077. The bounds leave
  // room for other CPUs' kernels and still catch bf16 logits (0.31).
  EXPECT_GE(precision.token_agreement, 0.75);
  EXPECT_LT(precision.motion_relative_error, 0.10);
}

}  // namespace
}  // namespace persona::model
