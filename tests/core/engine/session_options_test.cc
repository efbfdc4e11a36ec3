#include "core/engine/session_options.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"

#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

TEST(ValidateAudioFormatTest, AcceptsTheDocumentedRanges) {
  EXPECT_TRUE(ValidateAudioFormat(kMinSampleRateHz, 1).ok());
  EXPECT_TRUE(ValidateAudioFormat(kMaxSampleRateHz, kMaxAudioChannels).ok());
  EXPECT_TRUE(ValidateAudioFormat(44100, 2).ok());
}

TEST(ValidateAudioFormatTest, NamesTheFieldAndTheRange) {
  EXPECT_THAT(
      ValidateAudioFormat(7999, 1),
      StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio.sample_rate_hz 7999 not supported (8000..48000)")));
  EXPECT_THAT(ValidateAudioFormat(96000, 1),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio.sample_rate_hz 96000")));
  EXPECT_THAT(ValidateAudioFormat(16000, 0),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio.num_channels 0 not supported (1..8)")));
  // Wide enough for an unsigned proto field that does not fit an int.
  EXPECT_THAT(ValidateAudioFormat(16000, 0x80000000LL),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio.num_channels 2147483648")));
}

TEST(ValidateWordTimingTest, RefusesNegativeReversedAndNonFiniteTimes) {
  EXPECT_TRUE(ValidateWordTiming({"hello", 0.0, 0.0}).ok());
  EXPECT_TRUE(ValidateWordTiming({"hello", 1.0, 1.5}).ok());
  const double nan = std::nan("");
  const double inf = std::numeric_limits<double>::infinity();
  for (const WordTiming& bad : {WordTiming{"a", -0.1, 1.0}, WordTiming{"b", 2.0, 1.0}, WordTiming{"c", nan, 1.0},
                                WordTiming{"d", 0.0, nan}, WordTiming{"e", 0.0, inf}}) {
    EXPECT_THAT(ValidateWordTiming(bad), StatusIs(absl::StatusCode::kInvalidArgument,
                                                  HasSubstr(absl::StrCat("word '", bad.word, "' has bad times"))));
  }
}

}  // namespace
}  // namespace persona::engine
