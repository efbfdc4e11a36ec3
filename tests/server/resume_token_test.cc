// Resume tokens: a checkpoint survives the round trip, and every token that
// must not resume a stream (changed, signed with another key, of another
// model or stream, too old, too large, another format) is refused with its
// reason.
#include "server/resume_token.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::server {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

engine::SessionCheckpoint SampleCheckpoint() {
  engine::SessionCheckpoint checkpoint;
  checkpoint.seed = 0xfeedbeefcafe1234ULL;
  checkpoint.replay_window = 3;
  checkpoint.next_frame = 384;
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    for (int t = 0; t < 32; ++t) checkpoint.content_tokens[part].push_back(t * 7 + part);
    if (part < motion::kNumBodyParts - 1) {
      for (int t = 0; t < 32 * 7; ++t) checkpoint.style_tokens[part].push_back((t * 13 + part) % 512);
    }
  }
  checkpoint.features.frame = 288;
  checkpoint.features.running_max_log10 = 2.5f;
  for (int m = 0; m < audio::kNumMels; ++m) checkpoint.features.previous_row[m] = 0.01f * m - 0.3f;
  checkpoint.assembler.first = false;
  checkpoint.assembler.position_x = 0.25;
  checkpoint.assembler.position_z = -0.5;
  checkpoint.assembler.silent_run = 17;
  checkpoint.assembler.idle_weight = 0.375;
  for (size_t d = 0; d < checkpoint.assembler.smoothed.size(); ++d) checkpoint.assembler.smoothed[d] = 0.001f * d;
  checkpoint.first_frame_latency_seconds = 4.5;
  return checkpoint;
}

persona::v1::SessionConfig SampleConfig(uint64_t seed = 7) {
  persona::v1::SessionConfig config;
  config.mutable_audio()->set_sample_rate_hz(16000);
  config.mutable_audio()->set_encoding(persona::v1::AUDIO_ENCODING_PCM_S16LE);
  config.mutable_options()->set_seed(seed);
  config.mutable_options()->set_profile(persona::v1::PROFILE_LOW_LATENCY);
  return config;
}

ResumeTokens Tokens(const std::string& key = std::string(32, 'k'), const std::string& model = "model-a-fp32") {
  return *ResumeTokens::Create(key, model, 30);
}

const absl::Time kIssued = absl::FromUnixSeconds(1'800'000'000);

TEST(ResumeTokenTest, ACheckpointSurvivesTheRoundTripExactly) {
  const ResumeTokens tokens = Tokens();
  const std::string digest = SessionConfigDigest(SampleConfig());
  const engine::SessionCheckpoint original = SampleCheckpoint();
  const std::string token = tokens.Issue(original, digest, "stream-7", kIssued);
  EXPECT_LE(token.size(), 8u * 1024) << "tokens stay small";
  auto resumed = tokens.Open(token, digest, kIssued + absl::Seconds(29));
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(resumed->stream_id, "stream-7");
  const engine::SessionCheckpoint* opened = &resumed->checkpoint;
  EXPECT_EQ(opened->seed, original.seed);
  EXPECT_EQ(opened->replay_window, original.replay_window);
  EXPECT_EQ(opened->next_frame, original.next_frame);
  EXPECT_EQ(opened->content_tokens, original.content_tokens);
  EXPECT_EQ(opened->style_tokens, original.style_tokens);
  EXPECT_EQ(opened->features.frame, original.features.frame);
  EXPECT_EQ(opened->features.running_max_log10, original.features.running_max_log10);
  EXPECT_EQ(opened->features.previous_row, original.features.previous_row);
  EXPECT_EQ(opened->assembler.first, original.assembler.first);
  EXPECT_EQ(opened->assembler.position_x, original.assembler.position_x);
  EXPECT_EQ(opened->assembler.position_z, original.assembler.position_z);
  EXPECT_EQ(opened->assembler.silent_run, original.assembler.silent_run);
  EXPECT_EQ(opened->assembler.idle_weight, original.assembler.idle_weight);
  EXPECT_EQ(opened->assembler.smoothed, original.assembler.smoothed);
  EXPECT_EQ(opened->first_frame_latency_seconds, original.first_frame_latency_seconds);
  // Frame 0's resume point has no running maximum yet.
  engine::SessionCheckpoint first = original;
  first.features = audio::FeatureResumePoint{};
  auto opened_first = tokens.Open(tokens.Issue(first, digest, "stream-7", kIssued), digest, kIssued);
  ASSERT_TRUE(opened_first.ok());
  EXPECT_EQ(opened_first->checkpoint.features.running_max_log10, -std::numeric_limits<float>::infinity());
}

TEST(ResumeTokenTest, AChangedByteAnywhereIsRefused) {
  const ResumeTokens tokens = Tokens();
  const std::string digest = SessionConfigDigest(SampleConfig());
  const std::string token = tokens.Issue(SampleCheckpoint(), digest, "stream-7", kIssued);
  for (size_t i = 1; i < token.size(); i += std::max<size_t>(1, token.size() / 97)) {
    std::string forged = token;
    forged[i] = static_cast<char>(forged[i] ^ 0x20);
    EXPECT_THAT(tokens.Open(forged, digest, kIssued), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("does not verify")))
        << "byte " << i;
  }
  EXPECT_THAT(tokens.Open(token.substr(0, token.size() - 1), digest, kIssued),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("does not verify")));
  EXPECT_THAT(tokens.Open("", digest, kIssued), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("truncated")));
}

TEST(ResumeTokenTest, AnotherKeyModelStreamOrFormatIsRefusedWithItsReason) {
  const std::string digest = SessionConfigDigest(SampleConfig());
  const std::string token = Tokens().Issue(SampleCheckpoint(), digest, "stream-7", kIssued);
  EXPECT_THAT(Tokens(std::string(32, 'x')).Open(token, digest, kIssued),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("another server's key")));
  EXPECT_THAT(Tokens(std::string(32, 'k'), "model-b-fp32").Open(token, digest, kIssued),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("issued for model model-a-fp32")));
  EXPECT_THAT(Tokens().Open(token, SessionConfigDigest(SampleConfig(/*seed=*/8)), kIssued),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("differ from those the stream began with")));
  std::string other_format = token;
  other_format[0] = 2;
  EXPECT_THAT(Tokens().Open(other_format, digest, kIssued),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("format 2")));
  EXPECT_THAT(Tokens().Open(std::string(kMaxResumeTokenBytes + 1, '\1'), digest, kIssued),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("longer than any")));
}

TEST(ResumeTokenTest, TokensExpireAndMustNotComeFromTheFuture) {
  const ResumeTokens tokens = Tokens();
  const std::string digest = SessionConfigDigest(SampleConfig());
  const std::string token = tokens.Issue(SampleCheckpoint(), digest, "stream-7", kIssued);
  EXPECT_THAT(tokens.Open(token, digest, kIssued + absl::Seconds(31)),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("expired")));
  EXPECT_TRUE(tokens.Open(token, digest, kIssued - absl::Seconds(4)).ok()) << "a little clock skew is fine";
  EXPECT_THAT(tokens.Open(token, digest, kIssued - absl::Seconds(60)),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("in the future")));
}

TEST(ResumeTokenTest, TheConfigDigestIgnoresOnlyTheResumeRequest) {
  persona::v1::SessionConfig config = SampleConfig();
  const std::string digest = SessionConfigDigest(config);
  config.mutable_resume()->set_token("anything");
  config.mutable_resume()->set_next_frame_index(99);
  EXPECT_EQ(SessionConfigDigest(config), digest);
  config.mutable_audio()->set_sample_rate_hz(48000);
  EXPECT_NE(SessionConfigDigest(config), digest);
}

TEST(ResumeTokenTest, KeysMustBeLongEnough) {
  EXPECT_THAT(ResumeTokens::Create(std::string(31, 'k'), "m", 30).status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("at least 32")));
  EXPECT_THAT(ResumeTokens::Create(std::string(32, 'k'), "m", 0).status(),
              StatusIs(absl::StatusCode::kInvalidArgument));
  auto random = RandomResumeKey();
  ASSERT_TRUE(random.ok());
  EXPECT_EQ(random->size(), kMinResumeKeyBytes);
  EXPECT_NE(*random, *RandomResumeKey());
}

}  // namespace
}  // namespace persona::server
