#include "core/engine/transcript_window.h"

#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/model/gesture_model.h"
#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

constexpr int kBuckets = 1024;

TEST(TranscriptWindowTest, NoWordsMeansNoTranscript) {
  TranscriptWindow transcript(16, kBuckets);
  EXPECT_TRUE(transcript.WordIds(0, 32).empty());
}

TEST(TranscriptWindowTest, EachFrameCarriesTheWordSpokenAtItsTime) {
  TranscriptWindow transcript(16, kBuckets);
  ASSERT_THAT(transcript.Add({{"hello", 1.0, 1.5}, {"world", 2.0, 2.2}}), IsOk());
  const std::vector<int32_t> ids = transcript.WordIds(/*start_frame=*/20, /*frames=*/60);
  ASSERT_EQ(ids.size(), 60u);
  const int32_t hello = model::HashWord("hello", kBuckets), world = model::HashWord("world", kBuckets);
  for (int i = 0; i < 60; ++i) {
    const double seconds = (20 + i) / 30.0;
    const int32_t expected = seconds >= 1.0 && seconds <= 1.5 ? hello : seconds >= 2.0 && seconds <= 2.2 ? world : 0;
    EXPECT_EQ(ids[i], expected) << "frame " << 20 + i;
  }
}

TEST(TranscriptWindowTest, ABadWordOrTooManyKeepNothingOfTheCall) {
  TranscriptWindow transcript(2, kBuckets);
  EXPECT_THAT(transcript.Add({{"fine", 0.0, 0.5}, {"reversed", 2.0, 1.0}}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("word 'reversed' has bad times")));
  EXPECT_TRUE(transcript.WordIds(0, 30).empty()) << "the good word of the refused call is not kept";
  EXPECT_THAT(transcript.Add({{"a", 0, 0.1}, {"b", 0.2, 0.3}, {"c", 0.4, 0.5}}),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("more than 2 pending transcript words")));
  EXPECT_THAT(transcript.Add({{"a", 0, 0.1}, {"b", 0.2, 0.3}}), IsOk());
}

TEST(TranscriptWindowTest, WordsEndedBeforeTheNextWindowAreDropped) {
  TranscriptWindow transcript(2, kBuckets);
  ASSERT_THAT(transcript.Add({{"early", 0.0, 0.5}, {"late", 3.0, 3.5}}), IsOk());
  transcript.DiscardEndedBefore(1.0);
  EXPECT_THAT(transcript.Add({{"third", 4.0, 4.5}}), IsOk()) << "room for one more after the drop";
  const std::vector<int32_t> ids = transcript.WordIds(0, 30);
  EXPECT_EQ(ids[5], 0) << "'early' is gone";
  transcript.Clear();
  EXPECT_TRUE(transcript.WordIds(0, 30).empty());
  EXPECT_EQ(transcript.RetainedBytes(), 0u);
}

}  // namespace
}  // namespace persona::engine
