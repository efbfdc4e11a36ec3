#include "server/proto_convert.h"

#include <gtest/gtest.h>

#include "core/model/model_config.h"

namespace persona::server {
namespace {

// The summary names the speakers a reference resembled, largest weight
// first, by id and name, leaving out the negligible ones.
TEST(MakeSummaryTest, ListsTheResembledSpeakersLargestFirst) {
  model::ModelConfig config = model::SmallConfig();
  config.speakers = {{"2", "scott", true}, {"103", "oliver", true}, {"104", "seth", true}};
  engine::SessionSummary summary;
  summary.frames = 30;
  summary.style_resembled_speakers = {0.2f, 0.795f, 0.005f};
  const persona::v1::StreamSummary proto = MakeSummary(summary, config);
  EXPECT_EQ(proto.frames(), 30u);
  ASSERT_EQ(proto.style_speakers_size(), 2);
  EXPECT_EQ(proto.style_speakers(0).speaker_id(), "103");
  EXPECT_EQ(proto.style_speakers(0).name(), "oliver");
  EXPECT_FLOAT_EQ(proto.style_speakers(0).weight(), 0.795f);
  EXPECT_EQ(proto.style_speakers(1).speaker_id(), "2");

  summary.style_resembled_speakers.clear();
  EXPECT_EQ(MakeSummary(summary, config).style_speakers_size(), 0) << "no reference: no speakers";
}

}  // namespace
}  // namespace persona::server
