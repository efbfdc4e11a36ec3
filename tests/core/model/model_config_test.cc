#include "core/model/model_config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::model {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

TEST(ModelConfigTest, PaperPresetHasTheAppendixSizes) {
  const ModelConfig c = PaperConfig();
  EXPECT_EQ(c.rvq.width, 512);
  EXPECT_EQ(c.rvq.depth, 3);
  EXPECT_EQ(c.rvq.dilation_growth, 3);
  EXPECT_EQ(c.rvq.code_dim, 128);
  EXPECT_EQ(c.rvq.num_codes, 512);
  EXPECT_EQ(c.rvq.num_quantizers, 8);
  EXPECT_EQ(c.rvq.num_semantic_regions, 5);
  EXPECT_EQ(c.rvq.region_size(), 102);
  EXPECT_EQ(c.cmt.num_layers, 8);
  EXPECT_EQ(c.cmt.num_heads, 6);
  EXPECT_EQ(c.cmt.latent_dim, 384);
  EXPECT_EQ(c.cmt.ff_dim, 1024);
  EXPECT_FLOAT_EQ(c.cmt.dropout, 0.2f);
  EXPECT_EQ(c.generation.steps, 18);
  EXPECT_FLOAT_EQ(c.generation.cmt_cfg_scale, 4.0f);
  EXPECT_FLOAT_EQ(c.generation.srt_cfg_scale, 3.0f);
  EXPECT_EQ(c.tokens_per_window(), 32);
  PERSONA_EXPECT_OK(ValidateConfig(c));
  PERSONA_EXPECT_OK(ValidateConfig(SmallConfig()));
}

TEST(ModelConfigTest, JsonRoundTripKeepsEveryField) {
  ModelConfig c = SmallConfig();
  c.speakers = {{"2", "scott", true}, {"4", "lawrence", false}};
  c.default_speaker_id = "4";
  c.generation.remask_alpha = 0.55f;
  c.rvq.kappa = 0.7f;
  PERSONA_ASSERT_OK_AND_ASSIGN(ModelConfig back, ConfigFromJson(ConfigToJson(c)));
  EXPECT_EQ(ConfigToJson(back), ConfigToJson(c));
  EXPECT_EQ(back.SpeakerIndex("4"), 1);
  EXPECT_TRUE(back.speakers[0].has_default_style);
}

TEST(ModelConfigTest, RejectsBadJsonWithFieldName) {
  EXPECT_THAT(ConfigFromJson("{"), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("not JSON")));
  EXPECT_THAT(ConfigFromJson(R"({"cmt": {"num_heads": "six"}})"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cmt.num_heads")));
  EXPECT_THAT(ConfigFromJson(R"({"preset": "huge"})"), StatusIs(absl::StatusCode::kInvalidArgument));
}

TEST(ModelConfigTest, ValidationNamesTheInconsistentField) {
  ModelConfig c = SmallConfig();
  c.cmt.num_heads = 5;  // 96 % 5 != 0
  EXPECT_THAT(ValidateConfig(c), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("num_heads")));
  c = SmallConfig();
  c.default_speaker_id = "99";
  EXPECT_THAT(ValidateConfig(c), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("default_speaker_id")));
}

TEST(ModelConfigTest, CmtSpeechInputIsThePresetsAndOlderConfigsKeepTheFrozenEncoder) {
  // The paper's CMTs read its (Whisper) speech encoder; the small preset's
  // default encoder gets too little training in stage 1 to be read alone.
  EXPECT_EQ(PaperConfig().cmt_speech, kCmtSpeechRvqEncoder);
  EXPECT_EQ(SmallConfig().cmt_speech, kCmtSpeechOwnEncoder);
  PERSONA_ASSERT_OK_AND_ASSIGN(ModelConfig round_trip, ConfigFromJson(ConfigToJson(SmallConfig())));
  EXPECT_EQ(round_trip.cmt_speech, kCmtSpeechOwnEncoder);
  // A config.json written before the key existed describes a model whose
  // CMTs read the RVQ-VAE's encoder, whatever its preset.
  PERSONA_ASSERT_OK_AND_ASSIGN(ModelConfig older, ConfigFromJson(R"({"preset": "small"})"));
  EXPECT_EQ(older.cmt_speech, kCmtSpeechRvqEncoder);
  EXPECT_THAT(ConfigFromJson(R"({"preset": "small", "cmt_speech": "whisper"})"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cmt_speech")));
  EXPECT_THAT(ConfigFromJson(R"({"preset": "small", "cmt_speech_dropout": 1.0})"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cmt_speech_dropout")));
  EXPECT_THAT(ConfigFromJson(R"({"preset": "small", "cmt_speech_hidden": 0})"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("cmt_speech_hidden")));
}

TEST(ModelConfigTest, DecodingOverridesChangeOnlyTheNamedSettings) {
  DecodingOptions decoding;
  ASSERT_THAT(ApplyDecodingOverrides("remask_random=1, steps=12", &decoding), IsOk());
  EXPECT_FLOAT_EQ(decoding.remask_random, 1.0f);
  EXPECT_EQ(decoding.steps, 12);
  EXPECT_FLOAT_EQ(decoding.cmt_cfg_scale, DecodingOptions().cmt_cfg_scale);
  ASSERT_THAT(ApplyDecodingOverrides("", &decoding), IsOk());
  EXPECT_EQ(decoding.steps, 12);

  // The text form reads back to the same settings.
  DecodingOptions copy;
  ASSERT_THAT(ApplyDecodingOverrides(DecodingToString(decoding), &copy), IsOk());
  EXPECT_EQ(copy, decoding);
}

TEST(ModelConfigTest, BadDecodingOverridesNameTheSettingAndChangeNothing) {
  DecodingOptions decoding;
  EXPECT_THAT(ApplyDecodingOverrides("temprature=0.5", &decoding),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("unknown setting 'temprature'")));
  EXPECT_THAT(ApplyDecodingOverrides("steps=many", &decoding),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("steps='many'")));
  EXPECT_THAT(ApplyDecodingOverrides("steps=8,remask_random=1.5", &decoding),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("remask_random")));
  EXPECT_EQ(decoding, DecodingOptions());
}

}  // namespace
}  // namespace persona::model
