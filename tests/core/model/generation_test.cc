// Behaviour of the PersonaGest networks and decoding algorithms that a user
// of the service would notice: routing, locked prefixes, guidance, the
// masking schedule, batching, checkpoints and the Whisper encoder.
#include "core/model/generation.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <set>

#include "core/audio/features.h"
#include "core/model/checkpoint.h"
#include "core/model/counter_noise.h"
#include "core/model/nn/grouped.h"
#include "core/model/torch_gesture_model.h"
#include "core/motion/body_parts.h"
#include "core/motion/motion_clip.h"
#include "tests/core/model/test_configs.h"
#include "tests/core/model/window_generator_test_peer.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace persona::model {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

// A batch of `samples` random windows for `net` with a locked prefix of
// `locked` tokens per part.
GenerationBatch RandomBatch(nn::PersonaNet& net, int samples, int locked, uint64_t seed) {
  const ModelConfig& c = net->config();
  const int64_t frames = c.window_frames, tokens = c.tokens_per_window();
  torch::manual_seed(seed);
  GenerationBatch batch;
  batch.frame_features = torch::randn({samples, frames, audio::kFrameFeatureDims});
  batch.speaker = torch::randint(0, c.num_speakers(), {samples}, torch::kLong);
  batch.global_style = torch::randn({samples, nn::kNumStyledParts, c.srt.latent_dim});
  batch.has_style = torch::ones({samples}, torch::kBool);
  for (int part = 0; part < nn::kNumParts; ++part) {
    auto ids = torch::full({samples, tokens}, -1, torch::kLong);
    ids.narrow(1, 0, locked).copy_(torch::randint(0, c.rvq.num_codes, {samples, locked}, torch::kLong));
    batch.locked_tokens.push_back(ids);
  }
  for (int s = 0; s < samples; ++s) batch.seeds.push_back(seed * 100 + s);
  batch.params.assign(static_cast<size_t>(samples), c.generation);
  return batch;
}

motion::MotionClip SyntheticClip(int frames, float amplitude, float frequency) {
  motion::MotionClip clip = motion::ZeroMotionClip(frames);
  for (int t = 0; t < frames; ++t) {
    for (int d = 3; d < motion::kPoseDims; ++d) {
      clip.poses[t * motion::kPoseDims + d] = amplitude * std::sin(frequency * t + 0.3f * d);
    }
    clip.trans[t * 3 + 1] = 1.3;
  }
  return clip;
}


class GenerationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(7);
    net_ = nn::PersonaNet(testing::TinyConfig());
    net_->eval();
  }
  nn::PersonaNet net_{nullptr};
};

TEST_F(GenerationTest, SmocNeverPicksAContentCodeOutsideTheTwoActiveRegions) {
  torch::InferenceMode guard;
  auto& rvq = net_->rvq();
  const RvqConfig& c = net_->config().rvq;
  const int64_t rows = 500;
  auto logits = torch::randn({rows, c.num_semantic_classes});
  auto allowed = rvq->RegionMask(logits);
  auto top2 = std::get<1>(logits.topk(2, -1));
  auto x = torch::randn({rows, c.code_dim}) * 0.05;
  // Deterministic search and training-time Gumbel sampling alike.
  for (bool gumbel : {false, true}) {
    auto indices = rvq->quantizer(0, 0)->SelectCodes(
        x, allowed, gumbel ? torch::full({rows}, 0.5) : torch::Tensor());
    for (int64_t r = 0; r < rows; ++r) {
      const int64_t region = indices[r].item<int64_t>() / c.region_size();
      EXPECT_TRUE(region == top2[r][0].item<int64_t>() || region == top2[r][1].item<int64_t>())
          << "row " << r << " picked code " << indices[r].item<int64_t>() << (gumbel ? " (gumbel)" : "");
    }
  }
  // The last num_codes - K * region_size codes belong to no region.
  EXPECT_FALSE(allowed.narrow(1, c.region_size() * c.num_semantic_regions,
                              c.num_codes - c.region_size() * c.num_semantic_regions)
                   .any()
                   .item<bool>());
}

TEST_F(GenerationTest, TrainingForwardRoutesContentTokensThroughPsi) {
  net_->train();
  const ModelConfig& c = net_->config();
  const int64_t frames = c.window_frames;
  std::vector<torch::Tensor> parts;
  for (int part = 0; part < nn::kNumParts; ++part) {
    parts.push_back(torch::randn({3, frames, motion::PartDims(static_cast<motion::BodyPart>(part))}));
  }
  auto out = net_->rvq()->forward(parts, torch::randn({3, frames, audio::kFrameFeatureDims}), {}, {}, {});
  auto top2 = std::get<1>(out.semantic_logits.topk(2, -1));  // (3, T', 2)
  for (int part = 0; part < 3; ++part) {  // Body parts only; face is a plain VQ.
    auto regions = torch::div(out.indices[part].select(2, 0), c.rvq.region_size(), "floor");
    auto ok = regions.eq(top2.select(2, 0)).logical_or(regions.eq(top2.select(2, 1)));
    EXPECT_TRUE(ok.all().item<bool>()) << nn::PartKey(part);
  }
  EXPECT_EQ(out.reconstruction[1].sizes(), parts[1].sizes());
  EXPECT_TRUE(torch::isfinite(out.commit_loss).item<bool>());
}

TEST_F(GenerationTest, TrainingForwardExposesTheContinuousStyleResidual) {
  // The contrastive loss reads z minus its content code: continuous, with a
  // gradient path straight to the encoder (not through sampled style codes).
  net_->train();
  const ModelConfig& c = net_->config();
  std::vector<torch::Tensor> parts;
  for (int part = 0; part < nn::kNumParts; ++part) {
    parts.push_back(torch::randn({2, c.window_frames, motion::PartDims(static_cast<motion::BodyPart>(part))}));
  }
  auto out = net_->rvq()->forward(parts, torch::randn({2, c.window_frames, audio::kFrameFeatureDims}), {}, {}, {});
  ASSERT_EQ(out.style_residual.size(), static_cast<size_t>(nn::kNumParts));
  for (int part = 0; part < nn::kNumStyledParts; ++part) {
    torch::NoGradGuard no_grad;
    auto content_code = net_->rvq()->ContentLatent(part, out.indices[part].select(2, 0));
    EXPECT_TRUE(torch::allclose(out.style_residual[part], out.latents[part] - content_code, 1e-5, 1e-6))
        << nn::PartKey(part);
  }
  auto loss = out.style_residual[0].pow(2).sum();
  ASSERT_TRUE(loss.requires_grad());
  auto grads = torch::autograd::grad({loss}, {out.latents[0]}, {}, true);
  EXPECT_TRUE(torch::allclose(grads[0], 2 * out.style_residual[0], 1e-5, 1e-6));
}

TEST_F(GenerationTest, LockedTokensNeverChangeAcrossDecodingSteps) {
  torch::InferenceMode guard;
  const int locked = 8;
  GenerationBatch batch = RandomBatch(net_, 2, locked, 11);
  int observed = 0;
  auto observer = [&](int part, int step, const torch::Tensor& ids, const torch::Tensor& is_mask) {
    ++observed;
    EXPECT_FALSE(is_mask.narrow(1, 0, locked).any().item<bool>()) << "part " << part << " step " << step;
    EXPECT_TRUE(ids.narrow(1, 0, locked).equal(batch.locked_tokens[part].narrow(1, 0, locked)))
        << "part " << part << " step " << step;
  };
  GenerationResult result = WindowGeneratorTestPeer::Generate(net_, batch, observer);
  EXPECT_EQ(observed, nn::kNumParts * batch.params[0].steps);
  for (int part = 0; part < nn::kNumParts; ++part) {
    EXPECT_TRUE(result.content_tokens[part].narrow(1, 0, locked).equal(
        batch.locked_tokens[part].narrow(1, 0, locked)));
    EXPECT_TRUE(result.content_tokens[part].ge(0).all().item<bool>());
    EXPECT_TRUE(result.content_tokens[part].lt(net_->config().rvq.num_codes).all().item<bool>());
  }
}

TEST_F(GenerationTest, LockedStyleTokensKeepThePrefixsStyleAndTheRestIsDrawn) {
  torch::InferenceMode guard;
  const int locked = 8;
  const ModelConfig& c = net_->config();
  GenerationBatch batch = RandomBatch(net_, 2, locked, 12);
  const int64_t tokens = c.tokens_per_window(), layers = c.rvq.num_style_layers();
  for (int part = 0; part < nn::kNumStyledParts; ++part) {
    auto style = torch::full({2, tokens, layers}, -1, torch::kLong);
    style.narrow(1, 0, locked).copy_(torch::randint(0, c.rvq.num_codes, {2, locked, layers}, torch::kLong));
    batch.locked_style_tokens.push_back(style);
  }
  GenerationResult result = WindowGeneratorTestPeer::Generate(net_, batch);
  for (int part = 0; part < nn::kNumStyledParts; ++part) {
    const auto& style = result.style_tokens[part];
    ASSERT_EQ(style.sizes(), (std::vector<int64_t>{2, tokens, layers}));
    EXPECT_TRUE(style.narrow(1, 0, locked).equal(batch.locked_style_tokens[part].narrow(1, 0, locked))) << part;
    EXPECT_TRUE(style.ge(0).all().item<bool>());
  }
  // Without locking, the prefix's style is drawn afresh (and differs).
  batch.locked_style_tokens.clear();
  GenerationResult free = WindowGeneratorTestPeer::Generate(net_, batch);
  bool differs = false;
  for (int part = 0; part < nn::kNumStyledParts; ++part) {
    differs = differs || !free.style_tokens[part].narrow(1, 0, locked).equal(result.style_tokens[part].narrow(1, 0, locked));
  }
  EXPECT_TRUE(differs);
}

TEST_F(GenerationTest, SmocSamplingDrawsBodyCodesOnlyFromTheRegionsPsiRoutesTheSpeechTo) {
  torch::InferenceMode guard;
  GenerationBatch batch = RandomBatch(net_, 3, 0, 13);
  for (DecodingOptions& params : batch.params) params.smoc_sampling = 1;
  GenerationResult result = WindowGeneratorTestPeer::Generate(net_, batch);
  auto& rvq = net_->rvq();
  auto speech = rvq->EncodeSpeech(batch.frame_features, batch.mel);
  auto logits = rvq->SemanticLogits(speech, rvq->EncodeText(batch.word_ids, 3, speech.size(1)));
  auto allowed = AllowedContentCodes(*rvq, logits);  // (P, B, T, codes)
  for (int part = 0; part < nn::kNumParts; ++part) {
    auto chosen = allowed[part].gather(-1, result.content_tokens[part].unsqueeze(-1)).squeeze(-1);
    EXPECT_TRUE(chosen.all().item<bool>()) << "part " << part << " drew a code outside its regions";
  }
  EXPECT_TRUE(allowed[nn::kFacePart].all().item<bool>()) << "the face has no SMoC routing";
  EXPECT_FALSE(allowed[0].all().item<bool>());
}

TEST_F(GenerationTest, TheSpeechFacePathSetsTheFaceFromTheAudioAndLeavesTheBody) {
  torch::InferenceMode guard;
  ASSERT_EQ(net_->config().face_path, kFacePathSpeech);
  ASSERT_TRUE(net_->speech_face());
  GenerationBatch batch = RandomBatch(net_, 2, 0, 14);
  GenerationResult result = WindowGeneratorTestPeer::Generate(net_, batch);
  auto expected = net_->speech_face()->forward(batch.frame_features, batch.speaker) *
                      net_->normalizer_std.narrow(0, motion::kFaceOffset, motion::kFaceDims) +
                  net_->normalizer_mean.narrow(0, motion::kFaceOffset, motion::kFaceDims);
  EXPECT_TRUE(torch::allclose(result.features.narrow(-1, motion::kFaceOffset, motion::kFaceDims), expected, 1e-5, 1e-5));
  // Other audio: another face; the body follows its tokens alone.
  GenerationBatch louder = batch;
  louder.frame_features = batch.frame_features + 1.0;
  auto face = net_->WithSpeechFace(result.features, louder.frame_features, batch.speaker);
  EXPECT_FALSE(torch::allclose(face.narrow(-1, motion::kFaceOffset, motion::kFaceDims),
                               result.features.narrow(-1, motion::kFaceOffset, motion::kFaceDims)));
  EXPECT_TRUE(torch::equal(face.narrow(-1, 0, motion::kFaceOffset), result.features.narrow(-1, 0, motion::kFaceOffset)));

  ModelConfig tokens = testing::TinyConfig();
  tokens.face_path = kFacePathTokens;
  EXPECT_FALSE(nn::PersonaNet(tokens)->speech_face()) << "no face path when faces come from tokens";
}

TEST_F(GenerationTest, RemaskedTokenCountFollowsTheCosineSchedule) {
  torch::InferenceMode guard;
  const int locked = 5, more_locked = 9;
  GenerationBatch batch = RandomBatch(net_, 2, locked, 3);
  // The second window locks more tokens: each sample follows its own count.
  for (auto& ids : batch.locked_tokens) {
    ids[1].narrow(0, 0, more_locked).copy_(torch::randint(0, net_->config().rvq.num_codes, {more_locked}));
  }
  for (DecodingOptions& params : batch.params) params.steps = 10;
  const int64_t tokens = net_->config().tokens_per_window();
  const int64_t free[] = {tokens - locked, tokens - more_locked};
  std::vector<int64_t> counts;
  auto observe = [&](int part, int step, const torch::Tensor&, const torch::Tensor& is_mask) {
    for (int64_t b = 0; b < is_mask.size(0); ++b) {
      EXPECT_EQ(is_mask[b].sum().item<int64_t>(), MaskedCount(step, batch.params[b].steps, free[b]))
          << "part " << part << ", sample " << b << ", step " << step;
    }
    if (part == 0) counts.push_back(is_mask[0].sum().item<int64_t>());
  };
  WindowGeneratorTestPeer::Generate(net_, batch, observe);
  ASSERT_EQ(counts.size(), 10u);
  EXPECT_EQ(counts.front(), free[0]) << "the first step masks every free token";
  EXPECT_EQ(counts.back(), 1) << "the last step re-masks exactly one token";
  for (size_t i = 1; i < counts.size(); ++i) EXPECT_LE(counts[i], counts[i - 1]);
  // round(cos(pi t / 2) * N) for the paper's 18 steps and 32 free tokens.
  EXPECT_EQ(MaskedCount(0, 18, 32), 32);
  EXPECT_EQ(MaskedCount(9, 18, 32), std::llround(std::cos(M_PI / 2 * 9.0 / 17) * 32));
  EXPECT_EQ(MaskedCount(17, 18, 32), 1);
}

TEST_F(GenerationTest, GuidanceEqualsUncondPlusScaleTimesDifference) {
  torch::InferenceMode guard;
  const ModelConfig& c = net_->config();
  const int64_t tokens = c.tokens_per_window();
  std::vector<nn::ContentMaskedTransformer> cmts;
  for (int part = 0; part < nn::kNumParts; ++part) cmts.push_back(net_->cmt(part));
  nn::GroupedContentTransformer grouped(cmts, c.cmt);
  auto ids = torch::randint(0, c.rvq.num_codes + 1, {nn::kNumParts, 3, tokens}, torch::kLong);
  auto speech = torch::randn({3, tokens, c.rvq.code_dim});
  auto speaker = torch::tensor({0, 1, 0}, torch::kLong);
  auto weights = OneHotSpeakerWeights(speaker, c.num_speakers(), nn::kNumParts);
  // The logits decoding uses: one batched forward of both halves, mixed.
  auto guided = GuidedContentLogits(grouped, ids, speech, weights, torch::full({3}, 4.0f), false);
  for (int part = 0; part < nn::kNumParts; ++part) {
    auto conditional = net_->cmt(part)(ids[part], speech, speaker, torch::ones({3}, torch::kBool));
    auto unconditional = net_->cmt(part)(ids[part], speech, speaker, torch::zeros({3}, torch::kBool));
    EXPECT_TRUE(torch::allclose(guided[part], unconditional + 4.0 * (conditional - unconditional), 1e-3, 1e-4))
        << "part " << part;
    EXPECT_FALSE(torch::allclose(conditional, unconditional)) << "the condition must matter";
  }
  auto plain = GuidedContentLogits(grouped, ids, speech, weights, torch::ones({3}), true);
  EXPECT_TRUE(torch::allclose(plain[1], net_->cmt(1)(ids[1], speech, speaker, torch::ones({3}, torch::kBool)),
                              1e-4, 1e-5));
  // Per sample; a scale of 1 gives the conditional logits exactly.
  EXPECT_TRUE(GuidanceMix(torch::full({1, 2}, 3.0f), torch::full({1, 2}, 1.0f), torch::tensor({4.0f, 1.0f}))
                  .equal(torch::tensor({{9.0f, 3.0f}})));
}

// Grouped execution (all parts in one batched pass) is an optimisation only:
// it must compute what each part's transformer computes.
TEST_F(GenerationTest, GroupedTransformersMatchThePerPartModules) {
  torch::InferenceMode guard;
  const ModelConfig& c = net_->config();
  const int64_t tokens = c.tokens_per_window(), batch = 3;
  std::vector<nn::ContentMaskedTransformer> cmts;
  for (int part = 0; part < nn::kNumParts; ++part) cmts.push_back(net_->cmt(part));
  nn::GroupedContentTransformer grouped_cmt(cmts, c.cmt);
  auto ids = torch::randint(0, c.rvq.num_codes + 1, {nn::kNumParts, batch, tokens}, torch::kLong);
  auto speech = torch::randn({batch, tokens, c.rvq.code_dim});
  auto speaker = torch::tensor({0, 1, 1}, torch::kLong);
  auto condition = torch::tensor({true, false, true});
  // Each part may take its own speaker: part 0's first sample takes
  // speaker 1, a one-hot row of the weights.
  auto weights = OneHotSpeakerWeights(speaker, c.num_speakers(), nn::kNumParts);
  weights[0][0] = torch::tensor({0.0f, 1.0f});
  // Three intra-op threads split the 3 rows one per thread
  // (SplitRowsAcrossThreads); one thread runs them together.
  const int threads = at::get_num_threads();
  at::set_num_threads(3);
  auto grouped = grouped_cmt.forward(ids, speech, weights, condition);
  at::set_num_threads(1);
  auto unsplit = grouped_cmt.forward(ids, speech, weights, condition);
  at::set_num_threads(threads);
  EXPECT_TRUE(torch::allclose(grouped, unsplit, 1e-5, 1e-6)) << "splitting the rows changed the cmt logits";
  for (int part = 0; part < nn::kNumParts; ++part) {
    auto part_speaker = part == 0 ? torch::tensor({1, 1, 1}, torch::kLong) : speaker;
    auto single = net_->cmt(part)(ids[part], speech, part_speaker, condition);
    EXPECT_TRUE(torch::allclose(grouped[part], single, 1e-4, 1e-5)) << "cmt part " << part;
  }
  // A mix of speakers is the mix of their embeddings: halfway between two
  // speakers' tokens in the input, so logits between theirs in general.
  weights[1][0] = torch::tensor({0.5f, 0.5f});
  auto halfway = grouped_cmt.forward(ids, speech, weights, condition)[1][0];
  EXPECT_FALSE(torch::allclose(halfway, grouped[1][0], 1e-4, 1e-5)) << "the mix must change the condition";
  std::vector<nn::StyleResidualTransformer> srts;
  for (int part = 0; part < nn::kNumStyledParts; ++part) srts.push_back(net_->srt(part));
  nn::GroupedStyleTransformer grouped_srt(srts, c.srt);
  auto content = torch::randint(0, c.rvq.num_codes, {nn::kNumStyledParts, batch, tokens}, torch::kLong);
  auto style_ids = torch::randint(0, c.rvq.num_codes, {nn::kNumStyledParts, batch, tokens}, torch::kLong);
  auto global = torch::randn({batch, nn::kNumStyledParts, c.srt.latent_dim});
  auto history = grouped_srt.AddLayer(grouped_srt.InputEmbedding(content), style_ids, 0);
  at::set_num_threads(3);
  auto grouped_logits = grouped_srt.forward(history, 1, global, condition);
  at::set_num_threads(1);
  auto unsplit_logits = grouped_srt.forward(history, 1, global, condition);
  at::set_num_threads(threads);
  EXPECT_TRUE(torch::allclose(grouped_logits, unsplit_logits, 1e-5, 1e-6)) << "splitting changed the srt logits";
  for (int part = 0; part < nn::kNumStyledParts; ++part) {
    auto& srt = net_->srt(part);
    auto single_history = srt->AddLayer(srt->InputEmbedding(content[part], {}, 0), style_ids[part], 0);
    EXPECT_TRUE(torch::allclose(history[part], single_history, 1e-5, 1e-6)) << "srt history " << part;
    auto single = srt(single_history, torch::full({batch}, 1, torch::kLong), global.select(1, part), condition);
    EXPECT_TRUE(torch::allclose(grouped_logits[part], single, 1e-4, 1e-5)) << "srt part " << part;
  }
}

TEST(SampleFromTopKTest, DrawsOnlyFromEachSamplesTopKAndFollowsTheSeed) {
  torch::manual_seed(4);
  auto logits = torch::randn({2, 3, 5, 40});
  const std::vector<uint64_t> seeds = {1, 2, 3};
  // Samples 0 and 2 keep ceil(0.1 x 40) = 4 logits, sample 1 only its best.
  const auto keep = torch::tensor({TopKKept(0.9, 40), int64_t{1}, TopKKept(0.9, 40)});
  const auto temperature = torch::ones({3});
  const auto draw = [&](CounterNoise& noise) {
    return SampleFromTopK(logits, keep, temperature, noise.NextUniformParts(2, {4, 5}));
  };
  CounterNoise noise(seeds, 200, torch::kCPU);
  auto kth = std::get<0>(logits.topk(4, -1)).narrow(-1, 3, 1).squeeze(-1);
  const auto best = logits.argmax(-1);
  std::set<int64_t> seen;
  for (int step = 0; step < 200; ++step) {
    auto tokens = draw(noise);
    auto chosen = logits.gather(-1, tokens.unsqueeze(-1)).squeeze(-1);
    ASSERT_TRUE(chosen.ge(kth).all().item<bool>()) << "a token outside the top 4";
    ASSERT_TRUE(tokens.select(1, 1).equal(best.select(1, 1))) << "sample 1 keeps one logit";
    seen.insert(tokens[0][0][0].item<int64_t>());
  }
  EXPECT_GT(seen.size(), 1u) << "it samples, not argmax";
  CounterNoise again(seeds, 1, torch::kCPU), fresh(seeds, 1, torch::kCPU), other({4, 5, 6}, 1, torch::kCPU);
  const auto drawn = draw(again);
  EXPECT_TRUE(drawn.equal(draw(fresh))) << "the same seeds drew other tokens";
  EXPECT_FALSE(drawn.equal(draw(other))) << "other seeds drew the same tokens";
}

TEST(SemanticScoreTest, IsZeroForUniformAndOneForCertain) {
  auto scores = SemanticScore(torch::tensor({{0.f, 0.f, 0.f, 0.f, 0.f}, {100.f, 0.f, 0.f, 0.f, 0.f}}));
  EXPECT_NEAR(scores[0].item<float>(), 0.0, 1e-6);
  EXPECT_NEAR(scores[1].item<float>(), 1.0, 1e-6);
}

// Requests for the GestureModel interface.
std::vector<WindowRequest> Requests(const ModelConfig& c, int count) {
  std::vector<WindowRequest> requests(count);
  for (int i = 0; i < count; ++i) {
    WindowRequest& r = requests[i];
    r.speaker_index = i % c.num_speakers();
    r.audio_features.resize(static_cast<size_t>(c.window_frames) * audio::kFrameFeatureDims);
    for (size_t k = 0; k < r.audio_features.size(); ++k) {
      r.audio_features[k] = std::sin(0.01f * k * (i + 1));
    }
    for (auto& tokens : r.locked_tokens) {
      for (int t = 0; t < (i == 0 ? 0 : 4 + i); ++t) tokens.push_back((t * 7 + i) % c.rvq.num_codes);
    }
    r.decoding.steps = c.generation.steps;
    r.seed = 1000 + i;
  }
  // Same locked count per request is not required across requests.
  return requests;
}

// Sets libtorch's intra-op thread count while in scope.
class IntraOpThreads {
 public:
  explicit IntraOpThreads(int threads) : previous_(at::get_num_threads()) { at::set_num_threads(threads); }
  ~IntraOpThreads() { at::set_num_threads(previous_); }
  IntraOpThreads(const IntraOpThreads&) = delete;
  IntraOpThreads& operator=(const IntraOpThreads&) = delete;

 private:
  int previous_;
};

class BatchedGenerationTest : public ::testing::TestWithParam<int> {};

// One thread: the three windows share every forward pass. Two: the model
// splits them across the threads (RunGroupParallel), and a lone window's
// rows (SplitRowsAcrossThreads).
TEST_P(BatchedGenerationTest, BatchedGenerationEqualsPerSampleGeneration) {
  const IntraOpThreads threads(GetParam());
  const ModelConfig config = testing::TinyConfig();
  PERSONA_ASSERT_OK_AND_ASSIGN(auto model, CreateRandomGestureModel(config, 5, testing::TestLoadOptions()));
  std::vector<WindowRequest> requests = Requests(config, 3);
  PERSONA_ASSERT_OK_AND_ASSIGN(auto batched, model->GenerateWindows(requests, nullptr));
  ASSERT_EQ(batched.size(), 3u);
  for (size_t i = 0; i < requests.size(); ++i) {
    PERSONA_ASSERT_OK_AND_ASSIGN(auto single, model->GenerateWindows({requests[i]}, nullptr));
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      EXPECT_EQ(single[0].content_tokens[part], batched[i].content_tokens[part]) << "request " << i;
    }
    ASSERT_EQ(single[0].motion_features.size(), batched[i].motion_features.size());
    for (size_t k = 0; k < single[0].motion_features.size(); ++k) {
      ASSERT_NEAR(single[0].motion_features[k], batched[i].motion_features[k], 1e-4) << "request " << i;
    }
  }
  // Same seed, same input, same device: same output.
  PERSONA_ASSERT_OK_AND_ASSIGN(auto again, model->GenerateWindows(requests, nullptr));
  EXPECT_EQ(again[1].content_tokens[2], batched[1].content_tokens[2]);
  EXPECT_EQ(again[2].motion_features, batched[2].motion_features);
}

INSTANTIATE_TEST_SUITE_P(IntraOpThreads, BatchedGenerationTest, ::testing::Values(1, 2));

TEST(GestureModelTest, RejectsMalformedRequestsNamingTheField) {
  const ModelConfig config = testing::TinyConfig();
  PERSONA_ASSERT_OK_AND_ASSIGN(auto model, CreateRandomGestureModel(config, 5, testing::TestLoadOptions()));
  std::vector<WindowRequest> requests = Requests(config, 2);
  requests[1].audio_features.pop_back();
  EXPECT_THAT(model->GenerateWindows(requests, nullptr),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("window request 1: audio_features")));
  requests = Requests(config, 1);
  requests[0].speaker_index = 9;
  EXPECT_THAT(model->GenerateWindows(requests, nullptr),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("speaker index")));
  requests = Requests(config, 2);
  requests[1].locked_tokens[2].push_back(1);
  EXPECT_THAT(model->GenerateWindows(requests, nullptr),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("locked_tokens[2]")));
  requests = Requests(config, 3);
  requests[2].decoding.steps = kMaxDecodingSteps + 1;
  EXPECT_THAT(model->GenerateWindows(requests, nullptr),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("window request 2: decoding: steps")));
}

// Windows of different profiles and decoding settings share one call and
// its forward passes, and each gets what it would have alone: a window
// leaves the content loop after its own steps, and its noise is drawn at
// draws fixed by the step and style layer, not by its neighbours' steps.
TEST_P(BatchedGenerationTest, WindowsWithDifferentDecodingSettingsShareACallAndEachGetsItsOwnResult) {
  const IntraOpThreads threads(GetParam());
  const ModelConfig config = testing::TinyConfig();
  PERSONA_ASSERT_OK_AND_ASSIGN(auto model, CreateRandomGestureModel(config, 6, testing::TestLoadOptions()));
  std::vector<WindowRequest> requests = Requests(config, 4);
  requests[0].decoding.steps = 18;
  requests[1].decoding.steps = 4;  // The low-latency profile's.
  requests[1].decoding.temperature = 0.6f;
  requests[1].decoding.topk_filter = 0.75f;
  requests[1].decoding.cmt_cfg_scale = 1.0f;
  requests[2].decoding.steps = 1;
  requests[2].decoding.srt_cfg_scale = 1.0f;
  requests[2].decoding.remask_random = 0.0f;
  requests[2].decoding.smoothing_frames = 2.0f;
  requests[3].decoding.steps = 7;
  requests[3].decoding.smoc_sampling = 1;
  requests[3].decoding.remask_alpha = 0.9f;
  requests[3].decoding.remask_beta = 0.1f;
  requests[3].decoding.cmt_cfg_scale = 6.0f;
  PERSONA_ASSERT_OK_AND_ASSIGN(auto batched, model->GenerateWindows(requests, nullptr));
  ASSERT_EQ(batched.size(), requests.size());
  // On one thread every window's rows go through the same products alone
  // and batched: equal tokens. On two the batch is split into groups whose
  // matrix products take other BLAS paths (other row counts) than a lone
  // window's rows: last-bit differences may flip a near-tie draw, no more.
  const bool exact = GetParam() == 1;
  for (size_t i = 0; i < requests.size(); ++i) {
    PERSONA_ASSERT_OK_AND_ASSIGN(auto single, model->GenerateWindows({requests[i]}, nullptr));
    int64_t tokens = 0, equal = 0;
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      for (auto field : {&WindowResult::content_tokens, &WindowResult::style_tokens}) {
        const auto& a = (single[0].*field)[part];
        const auto& b = (batched[i].*field)[part];
        ASSERT_EQ(a.size(), b.size());
        if (exact) {
          EXPECT_EQ(a, b) << "request " << i << " part " << part;
        }
        for (size_t k = 0; k < a.size(); ++k) equal += a[k] == b[k];
        tokens += static_cast<int64_t>(a.size());
      }
    }
    EXPECT_GE(static_cast<double>(equal), 0.98 * static_cast<double>(tokens)) << "request " << i;
    ASSERT_EQ(single[0].motion_features.size(), batched[i].motion_features.size());
    double largest = 0;
    for (size_t k = 0; k < single[0].motion_features.size(); ++k) {
      largest = std::max<double>(largest, std::abs(single[0].motion_features[k] - batched[i].motion_features[k]));
    }
    EXPECT_LE(largest, exact ? 1e-4 : 1e-2) << "request " << i;
  }
  // The settings matter: the 18-step window decoded in 4 steps differs.
  std::vector<WindowRequest> fewer = {requests[0]};
  fewer[0].decoding.steps = 4;
  PERSONA_ASSERT_OK_AND_ASSIGN(auto four, model->GenerateWindows(fewer, nullptr));
  bool differs = false;
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    differs = differs || four[0].content_tokens[part] != batched[0].content_tokens[part];
  }
  EXPECT_TRUE(differs);
}

TEST(MaskedCountTest, OneStepDecodesEveryFreeTokenAndTheLastStepOne) {
  EXPECT_EQ(MaskedCount(0, 1, 24), 24);
  EXPECT_EQ(MaskedCount(0, 4, 24), 24);
  EXPECT_EQ(MaskedCount(3, 4, 24), 1);
  EXPECT_EQ(MaskedCount(0, 4, 0), 0);
}

TEST(GestureModelTest, StyleIsEncodedOnceAndDeterministically) {
  const ModelConfig config = testing::TinyConfig();
  PERSONA_ASSERT_OK_AND_ASSIGN(auto model, CreateRandomGestureModel(config, 9, testing::TestLoadOptions()));
  PERSONA_ASSERT_OK_AND_ASSIGN(auto calm, model->EncodeStyle(SyntheticClip(90, 0.05f, 0.1f)));
  PERSONA_ASSERT_OK_AND_ASSIGN(auto calm_again, model->EncodeStyle(SyntheticClip(90, 0.05f, 0.1f)));
  std::vector<WindowRequest> requests = Requests(config, 1);
  requests[0].style = calm;
  PERSONA_ASSERT_OK_AND_ASSIGN(auto a, model->GenerateWindows(requests, nullptr));
  requests[0].style = calm_again;
  PERSONA_ASSERT_OK_AND_ASSIGN(auto b, model->GenerateWindows(requests, nullptr));
  EXPECT_EQ(a[0].motion_features, b[0].motion_features);
  EXPECT_THAT(model->EncodeStyle(SyntheticClip(3, 0.1f, 0.1f)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("has 3 frames (30 fps); allowed 4..3600")));
  // Longer than the model encodes: refused, not cut.
  EXPECT_THAT(model->EncodeStyle(SyntheticClip(kMaxStyleReferenceFrames + 1, 0.1f, 0.1f)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("allowed 4..3600")));
}

// A long reference encoded a slice at a time, as the inference worker does
// so that other sessions' windows run between slices, conditions generation
// as the reference encoded at once does.
TEST(GestureModelTest, AStyleEncodedInSlicesEqualsOneEncodedAtOnce) {
  for (const ModelConfig& config : {testing::TinyConfig(), SmallConfig()}) {
    PERSONA_ASSERT_OK_AND_ASSIGN(auto model, CreateRandomGestureModel(config, 9, testing::TestLoadOptions()));
    // A chirp, so that no stretch of the clip repeats another.
    motion::MotionClip clip = motion::ZeroMotionClip(701);
    for (int t = 0; t < clip.num_frames; ++t) {
      for (int d = 3; d < motion::kPoseDims; ++d) {
        clip.poses[t * motion::kPoseDims + d] = 0.4f * std::sin(0.05f * t * (1 + t / 300.0f) + 0.3f * d);
      }
      clip.trans[t * 3 + 1] = 1.3;
    }
    PERSONA_ASSERT_OK_AND_ASSIGN(auto whole, model->EncodeStyle(clip));
    const StyleReference reference{clip, kAllStyledParts};
    PERSONA_ASSERT_OK_AND_ASSIGN(auto encoding, model->BeginStyles(absl::MakeConstSpan(&reference, 1)));
    int slices = 0;
    for (bool done = false; !done; ++slices) {
      PERSONA_ASSERT_OK_AND_ASSIGN(done, encoding->Advance(48));
    }
    EXPECT_GE(slices, 10) << "700 frames in slices of about 48";
    PERSONA_ASSERT_OK_AND_ASSIGN(auto sliced, encoding->Finish());
    std::vector<WindowRequest> requests = Requests(config, 1);
    requests[0].style = whole;
    PERSONA_ASSERT_OK_AND_ASSIGN(auto a, model->GenerateWindows(requests, nullptr));
    requests[0].style = sliced;
    PERSONA_ASSERT_OK_AND_ASSIGN(auto b, model->GenerateWindows(requests, nullptr));
    EXPECT_EQ(a[0].style_tokens, b[0].style_tokens) << config.name;
    ASSERT_EQ(a[0].motion_features.size(), b[0].motion_features.size());
    for (size_t i = 0; i < a[0].motion_features.size(); ++i) {
      ASSERT_NEAR(a[0].motion_features[i], b[0].motion_features[i], 1e-4) << config.name << " value " << i;
    }
  }
}

// Part-wise mixing: each styled part follows the reference that drives it,
// the others are untouched by it.
TEST(GestureModelTest, PartWiseStylesTakeEachPartFromItsOwnReference) {
  const ModelConfig config = testing::TinyConfig();
  PERSONA_ASSERT_OK_AND_ASSIGN(auto model, CreateRandomGestureModel(config, 9, testing::TestLoadOptions()));
  const motion::MotionClip calm = SyntheticClip(90, 0.05f, 0.1f), lively = SyntheticClip(90, 0.6f, 2.5f);
  constexpr int kUpper = static_cast<int>(motion::BodyPart::kUpper);
  constexpr int kHands = static_cast<int>(motion::BodyPart::kHands);
  constexpr int kLower = static_cast<int>(motion::BodyPart::kLower);
  StyledParts upper_only{};
  upper_only[kUpper] = true;
  PERSONA_ASSERT_OK_AND_ASSIGN(auto all_calm, model->EncodeStyle(calm));
  PERSONA_ASSERT_OK_AND_ASSIGN(auto all_lively, model->EncodeStyle(lively));
  const std::vector<StyleReference> mix = {{lively, upper_only}, {calm, kAllStyledParts}};
  PERSONA_ASSERT_OK_AND_ASSIGN(auto mixed, model->EncodeStyles(mix));
  auto generate = [&](std::shared_ptr<const StyleCondition> style) {
    std::vector<WindowRequest> requests = Requests(config, 1);
    requests[0].style = std::move(style);
    // Random weights condition weakly: strong guidance and no top-k cut let
    // the style show in the sampled tokens.
    requests[0].decoding.srt_cfg_scale = 50.0f;
    requests[0].decoding.topk_filter = 0.0f;
    auto result = model->GenerateWindows(requests, nullptr);
    EXPECT_TRUE(result.ok()) << result.status();
    return result.ok() ? (*result)[0] : WindowResult();
  };
  const WindowResult a = generate(all_calm), b = generate(all_lively), m = generate(mixed);
  // (The tiny random model's lower body barely listens to style; the upper
  // body and hands do, which is what makes the checks below bite.)
  for (int part : {kUpper, kHands}) {
    ASSERT_NE(a.style_tokens[part], b.style_tokens[part]) << "the reference does not reach part " << part;
  }
  EXPECT_EQ(m.style_tokens[kUpper], b.style_tokens[kUpper]);
  EXPECT_EQ(m.style_tokens[kHands], a.style_tokens[kHands]);
  EXPECT_EQ(m.style_tokens[kLower], a.style_tokens[kLower]);

  EXPECT_THAT(model->EncodeStyles({}), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("no style reference")));
  const std::vector<StyleReference> face_only = {{calm, StyledParts{false, false, false, true}}};
  EXPECT_THAT(model->EncodeStyles(face_only),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("drives no styled part")));
}

// The reference clip reaches the Style Residual Transformer: different
// clips give different global style tokens and different style logits.
TEST_F(GenerationTest, ContentTransformersReadTheirOwnSpeechEncoder) {
  torch::InferenceMode guard;
  ASSERT_EQ(net_->config().cmt_speech, kCmtSpeechOwnEncoder);
  ASSERT_TRUE(net_->cmt_speech_encoder());
  GenerationResult before = WindowGeneratorTestPeer::Generate(net_, RandomBatch(net_, 2, 0, 9));
  for (auto& parameter : net_->cmt_speech_encoder()->parameters()) parameter.add_(torch::randn_like(parameter));
  GenerationResult after = WindowGeneratorTestPeer::Generate(net_, RandomBatch(net_, 2, 0, 9));
  bool changed = false;
  for (int part = 0; part < nn::kNumParts; ++part) {
    changed = changed || !torch::equal(before.content_tokens[part], after.content_tokens[part]);
  }
  EXPECT_TRUE(changed) << "the CMTs' content tokens ignore their speech encoder";

  ModelConfig frozen = testing::TinyConfig();
  frozen.cmt_speech = kCmtSpeechRvqEncoder;
  EXPECT_FALSE(nn::PersonaNet(frozen)->cmt_speech_encoder()) << "no own encoder when the CMTs read the RVQ-VAE's";
}

TEST_F(GenerationTest, ReferenceStyleConditionsTheStyleTransformer) {
  torch::InferenceMode guard;
  auto features = [&](float amplitude, float frequency) {
    motion::MotionClip clip = SyntheticClip(96, amplitude, frequency);
    motion::FeatureSequence f = motion::ClipToFeatures(clip);
    return net_->Normalize(torch::from_blob(f.values.data(), {1, 96, motion::kFrameFeatureDims}).clone());
  };
  // The global style tokens of each clip's first style chunk.
  auto global_style = [&](const torch::Tensor& normalized) {
    auto indices = net_->rvq()->Tokenize(net_->SplitParts(normalized));
    const int64_t chunk = std::min<int64_t>(indices[0].size(1), StyleChunkTokens(net_->config()));
    return SumChunkGlobalStyles(net_, indices, 0, 1, chunk).unsqueeze(0);
  };
  auto calm = global_style(features(0.05f, 0.1f));
  auto lively = global_style(features(0.8f, 0.9f));
  ASSERT_EQ(calm.sizes(), (std::vector<int64_t>{1, nn::kNumStyledParts, net_->config().srt.latent_dim}));
  EXPECT_FALSE(torch::allclose(calm, lively));
  auto& srt = net_->srt(0);
  const int64_t tokens = net_->config().tokens_per_window();
  auto content = torch::randint(0, net_->config().rvq.num_codes, {1, tokens}, torch::kLong);
  auto input = srt->InputEmbedding(content, {}, 0);
  auto layer = torch::zeros({1}, torch::kLong);
  auto yes = torch::ones({1}, torch::kBool);
  auto with_calm = srt(input, layer, calm.select(1, 0), yes);
  auto with_lively = srt(input, layer, lively.select(1, 0), yes);
  EXPECT_FALSE(torch::allclose(with_calm, with_lively)) << "style must change the logits";
}

// A reference picks the known speakers whose descriptor it is nearest,
// scale-free, and never an unknown speaker.
TEST(ReferenceSpeakerWeightsTest, PicksTheNearestKnownSpeaker) {
  torch::manual_seed(3);
  auto speakers = torch::randn({4, 12});
  const std::vector<bool> known = {true, true, true, false};
  auto weights = ReferenceSpeakerWeights(speakers[2], speakers, known, 0.25);
  ASSERT_EQ(weights.sizes(), (std::vector<int64_t>{4}));
  EXPECT_NEAR(weights.sum().item<double>(), 1.0, 1e-6);
  EXPECT_GT(weights[2].item<double>(), 0.99);
  // Speaker 3 is not known: even its exact descriptor does not pick it.
  auto unknown = ReferenceSpeakerWeights(speakers[3], speakers, known, 0.25);
  EXPECT_EQ(unknown[3].item<double>(), 0.0);
  EXPECT_NEAR(unknown.sum().item<double>(), 1.0, 1e-6);
  // Halfway between two speakers weighs them alike; scaling everything by
  // 100 changes nothing (distances are in units of the speakers' gaps).
  auto halfway = ReferenceSpeakerWeights((speakers[0] + speakers[1]) / 2, speakers, {true, true, false, false}, 0.25);
  EXPECT_NEAR(halfway[0].item<double>(), 0.5, 1e-5);
  auto near_two = speakers[2] + 0.3 * (speakers[0] - speakers[2]);
  auto base = ReferenceSpeakerWeights(near_two, speakers, known, 0.25);
  EXPECT_TRUE(torch::allclose(ReferenceSpeakerWeights(near_two * 100, speakers * 100, known, 0.25), base, 1e-5, 1e-6));
  // A higher temperature blends more.
  EXPECT_LT(ReferenceSpeakerWeights(near_two, speakers, known, 10.0)[2].item<double>(), base[2].item<double>());
}

// The descriptor: the mean over time of the chosen parts' dims.
TEST_F(GenerationTest, MeanPoseOfPartsAveragesTheChosenPartsOverTime) {
  torch::InferenceMode guard;
  auto features = torch::randn({2, 8, motion::kFrameFeatureDims});
  auto parts = net_->SplitParts(features.mean(1, true));
  auto upper_lower = MeanPoseOfParts(net_, features, {true, false, true});
  EXPECT_TRUE(torch::allclose(upper_lower, torch::cat({parts[0].flatten(1), parts[2].flatten(1)}, 1)));
  EXPECT_EQ(MeanPoseOfParts(net_, features, {false, true, false}).size(1), parts[1].flatten(1).size(1));
}

// A reference clip of a known speaker conditions the driven parts' CMTs on
// that speaker, whatever speaker_id the session names: a reference of
// speaker 1 given to a session of speaker 0 draws speaker 1's content tokens
// for the parts it drives, and speaker 0's for the rest (the face).
TEST(GestureModelTest, AReferenceConditionsTheDrivenPartsContentOnItsNearestSpeaker) {
  ModelConfig config = testing::TinyConfig();
  for (SpeakerEntry& speaker : config.speakers) speaker.has_default_style = true;
  torch::manual_seed(11);
  nn::PersonaNet net(config);
  net->eval();
  const motion::MotionClip reference = SyntheticClip(96, 0.6f, 2.5f);
  {
    torch::InferenceMode guard;
    auto normalized = [&](const motion::MotionClip& clip) {
      motion::FeatureSequence f = motion::ClipToFeatures(clip);
      return net->Normalize(
          torch::from_blob(f.values.data(), {1, clip.num_frames, motion::kFrameFeatureDims}).clone());
    };
    // Speaker 1 holds itself as the reference does on average, speaker 0
    // as a calm clip does.
    auto mean_pose = [&](const motion::MotionClip& clip) {
      return net->Denormalize(normalized(clip).mean(1)).squeeze(0);
    };
    net->speaker_rest_pose[0].copy_(mean_pose(SyntheticClip(96, 0.05f, 0.1f)));
    net->speaker_rest_pose[1].copy_(mean_pose(reference));
  }
  const std::string dir = persona::testing::MakeTempDir("reference_speaker_model");
  PERSONA_ASSERT_OK(SaveModelDirectory(net, dir, "# card\n"));
  PERSONA_ASSERT_OK_AND_ASSIGN(auto model, LoadGestureModel(dir, testing::TestLoadOptions()));
  PERSONA_ASSERT_OK_AND_ASSIGN(auto style, model->EncodeStyle(reference));
  ASSERT_EQ(style->resembled_speakers().size(), 2u);
  EXPECT_GT(style->resembled_speakers()[1], 0.95f) << "the reference is speaker 1's posture exactly";
  auto generate = [&](int speaker, std::shared_ptr<const StyleCondition> condition) {
    std::vector<WindowRequest> requests = Requests(config, 1);
    requests[0].speaker_index = speaker;
    requests[0].style = std::move(condition);
    requests[0].decoding.topk_filter = 0.0f;  // Let the random model's condition show.
    auto result = model->GenerateWindows(requests, nullptr);
    EXPECT_TRUE(result.ok()) << result.status();
    return result.ok() ? (*result)[0] : WindowResult();
  };
  const WindowResult as_zero = generate(0, style), as_one = generate(1, style), plain_zero = generate(0, nullptr);
  constexpr int kFace = static_cast<int>(motion::BodyPart::kFace);
  bool speaker_matters = false;
  for (int part = 0; part < nn::kNumStyledParts; ++part) {
    EXPECT_EQ(as_zero.content_tokens[part], as_one.content_tokens[part]) << "part " << part;
    speaker_matters = speaker_matters || as_zero.content_tokens[part] != plain_zero.content_tokens[part];
  }
  EXPECT_TRUE(speaker_matters) << "the reference did not move any driven part's content";
  EXPECT_EQ(as_zero.content_tokens[kFace], plain_zero.content_tokens[kFace]) << "the face is never styled";
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(21);
    net_ = nn::PersonaNet(testing::TinyConfig());
    dir_ = persona::testing::MakeTempDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  nn::PersonaNet net_{nullptr};
  std::string dir_;
};

TEST_F(CheckpointTest, SaveLoadGenerateIsIdentical) {
  PERSONA_ASSERT_OK(SaveModelDirectory(net_, dir_, "# card\n"));
  PERSONA_ASSERT_OK_AND_ASSIGN(nn::PersonaNet loaded, LoadPersonaNetDirectory(dir_));
  EXPECT_EQ(SerializeSafetensors(ExportState(loaded, false)), SerializeSafetensors(ExportState(net_, false)));
  net_->eval();
  torch::InferenceMode guard;
  GenerationResult a = WindowGeneratorTestPeer::Generate(net_, RandomBatch(net_, 2, 3, 5));
  GenerationResult b = WindowGeneratorTestPeer::Generate(loaded, RandomBatch(loaded, 2, 3, 5));
  for (int part = 0; part < nn::kNumParts; ++part) {
    EXPECT_TRUE(a.content_tokens[part].equal(b.content_tokens[part]));
  }
  EXPECT_TRUE(a.features.equal(b.features));
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(dir_) / kModelCardFileName));
}

TEST_F(CheckpointTest, RejectsBadCheckpointsNamingTheTensor) {
  SafetensorsFile file = ExportState(net_, false);
  const std::string name = "cmt.hands.head.out.weight";
  ASSERT_TRUE(file.tensors.count(name)) << "tensor naming changed";

  SafetensorsFile wrong_shape = file;
  wrong_shape.tensors[name].shape = {1, wrong_shape.tensors[name].NumElements()};
  EXPECT_THAT(ImportState(net_, wrong_shape, false, "m"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("'" + name + "' has shape")));

  SafetensorsFile missing = file;
  missing.tensors.erase(name);
  EXPECT_THAT(ImportState(net_, missing, false, "m"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("missing tensor '" + name)));

  SafetensorsFile extra = file;
  extra.tensors["rogue.weight"] = file.tensors[name];
  EXPECT_THAT(ImportState(net_, extra, false, "m"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("unexpected tensor 'rogue.weight'")));

  SafetensorsFile not_finite = file;
  const float nan = std::nanf("");
  std::memcpy(not_finite.tensors[name].data.data(), &nan, sizeof(nan));
  EXPECT_THAT(ImportState(net_, not_finite, false, "m"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("NaN")));

  const std::string bytes = SerializeSafetensors(file);
  EXPECT_THAT(LoadPersonaNet(ConfigToJson(net_->config()), bytes.substr(0, bytes.size() / 2), "half.safetensors"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("half.safetensors: tensor '")));
}

TEST(CheckpointSizeTest, SmallConfigCheckpointIsAtMost16MB) {
  torch::manual_seed(1);
  nn::PersonaNet net(SmallConfig());
  const size_t bytes = SerializeSafetensors(ExportState(net, false)).size();
  EXPECT_LE(bytes, 16'000'000u) << bytes << " bytes";
  int64_t parameters = 0;
  for (const auto& p : net->parameters()) parameters += p.numel();
  RecordProperty("small_checkpoint_bytes", std::to_string(bytes));
  RecordProperty("small_parameters", std::to_string(parameters));
}

ModelConfig TinyWhisperConfig() {
  ModelConfig config = testing::TinyConfig();
  config.speech.kind = "whisper_base";
  config.speech.whisper_state = 32;
  config.speech.whisper_heads = 2;
  config.speech.whisper_layers = 1;
  return config;
}

TEST(WhisperEncoderTest, ProducesTokenRateFeaturesDeterministically) {
  torch::manual_seed(3);
  nn::PersonaNet net(TinyWhisperConfig());
  net->eval();
  torch::InferenceMode guard;
  // A 128-frame window spans 4.27 s = 427 mel frames at 100 Hz.
  auto mel = torch::randn({2, 427, 80});
  auto features = torch::zeros({2, 128, audio::kFrameFeatureDims});
  auto a = net->rvq()->EncodeSpeech(features, mel);
  auto b = net->rvq()->EncodeSpeech(features, mel);
  EXPECT_EQ(a.sizes(), (std::vector<int64_t>{2, 32, net->config().rvq.code_dim}));
  EXPECT_TRUE(a.equal(b));
  EXPECT_FALSE(a[0].equal(a[1]));
}

TEST(WhisperEncoderTest, ImportsOpenAiNamedWeightsAndRejectsStrangers) {
  torch::manual_seed(3);
  nn::PersonaNet net(TinyWhisperConfig());
  // An "OpenAI" file: the encoder tensors under their original names.
  SafetensorsFile whisper;
  for (const auto& item : net->named_parameters()) {
    const std::string& name = item.key();
    const std::string prefix = "rvq.speech_whisper.encoder.";
    if (name.rfind(prefix, 0) != 0) continue;
    std::string openai = "encoder." + name.substr(prefix.size());
    for (auto [from, to] : {std::pair{".attn_", ".attn."}, std::pair{".mlp_", ".mlp."}}) {
      if (auto at = openai.find(from); at != std::string::npos) openai.replace(at, std::strlen(from), to);
    }
    auto values = torch::full_like(item.value(), 0.25).contiguous();
    TensorRecord record;
    record.shape = values.sizes().vec();
    record.data.assign(static_cast<const char*>(values.data_ptr()), values.numel() * sizeof(float));
    whisper.tensors[openai] = record;
  }
  auto buffer = net->named_buffers()["rvq.speech_whisper.encoder.positional_embedding"];
  TensorRecord positions;
  positions.shape = buffer.sizes().vec();
  auto host = buffer.contiguous();
  positions.data.assign(static_cast<const char*>(host.data_ptr()), host.numel() * sizeof(float));
  whisper.tensors["encoder.positional_embedding"] = positions;
  whisper.tensors["decoder.token_embedding.weight"] = positions;  // Ignored: decoder.
  PERSONA_ASSERT_OK(ImportWhisperWeights(net, whisper, "base.safetensors"));
  EXPECT_FLOAT_EQ(net->named_parameters()["rvq.speech_whisper.encoder.blocks.0.attn_query.weight"][0][0].item<float>(),
                  0.25f);
  whisper.tensors["encoder.blocks.7.attn.query.weight"] = positions;
  EXPECT_THAT(ImportWhisperWeights(net, whisper, "base.safetensors"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("unexpected Whisper tensor")));
}

}  // namespace
}  // namespace persona::model
