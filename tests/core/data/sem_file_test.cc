#include "core/data/sem_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::data {
namespace {

using ::persona::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

TEST(SemFileTest, ParsesTheRealBeat2Row) {
  PERSONA_ASSERT_OK_AND_ASSIGN(std::vector<SemSegment> rows,
                               ParseSemFile("01_beat_align\t0\t68.0\t68.0\t0.1\n", "10_kieks_0_6_6.txt"));
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].name, "01_beat_align");
  EXPECT_EQ(rows[0].end_s, 68.0);
  EXPECT_EQ(rows[0].score, 0.1);
  EXPECT_EQ(rows[0].category, SemanticCategory::kBeat);
}

TEST(SemFileTest, CategoryComesFromTheNameElseTheTenLevelScale) {
  EXPECT_EQ(CategoryFor("05_iconic_x", 0.1), SemanticCategory::kIconic);
  EXPECT_EQ(CategoryFor("02_Deictic_l", 0.9), SemanticCategory::kDeictic);
  EXPECT_EQ(CategoryFor("metaphoric", 0.0), SemanticCategory::kMetaphoric);
  const std::vector<std::pair<double, SemanticCategory>> levels = {
      {0.0, SemanticCategory::kNoGesture}, {0.1, SemanticCategory::kBeat},       {0.2, SemanticCategory::kDeictic},
      {0.4, SemanticCategory::kDeictic},   {0.5, SemanticCategory::kIconic},     {0.7, SemanticCategory::kIconic},
      {0.8, SemanticCategory::kMetaphoric}, {1.0, SemanticCategory::kMetaphoric}};
  for (const auto& [score, category] : levels) EXPECT_EQ(CategoryFor("07_other", score), category) << score;
  EXPECT_STREQ(SemanticCategoryName(SemanticCategory::kNoGesture), "nogesture");
}

TEST(SemFileTest, PerFrameLabelsTakeTheFirstCoveringRow) {
  PERSONA_ASSERT_OK_AND_ASSIGN(
      std::vector<SemSegment> rows,
      ParseSemFile("x\t0.5\t1.0\t0.5\t0.3\tpoint\r\n\nx\t0.9\t2.0\t1.1\t0.6\tshape\n", "s.txt"));
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].keywords, "point");
  const SemFrameLabels labels = FrameSemantics(rows, 70, 30);
  EXPECT_EQ(labels.category[0], 0);
  EXPECT_EQ(labels.intensity[0], 0.0f);
  EXPECT_EQ(labels.category[15], static_cast<int8_t>(SemanticCategory::kDeictic));  // t = 0.5.
  EXPECT_EQ(labels.category[30], static_cast<int8_t>(SemanticCategory::kDeictic));  // Both cover 1.0: first wins.
  EXPECT_EQ(labels.category[31], static_cast<int8_t>(SemanticCategory::kIconic));
  EXPECT_FLOAT_EQ(labels.intensity[31], 0.6f);
  EXPECT_EQ(labels.category[61], 0);
}

TEST(SemFileTest, MalformedRowsNameFileAndLine) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"a\t0\t1\n", "line 1: has 3 tab-separated fields"},
      {"ok\t0\t1\t1\t0.1\nb\tzero\t1\t1\t0.1\n", "line 2: start 'zero' is not a finite number"},
      {"c\t2\t1\t1\t0.1\n", "end 1 is before start 2"},
      {"d\t0\t1\t1\t1.5\n", "score 1.5 is outside [0, 1]"},
      {"e\t0\tnan\t1\t0.5\n", "end 'nan' is not a finite number"},
  };
  for (const auto& [text, problem] : cases) {
    EXPECT_THAT(ParseSemFile(text, "3_bad.txt"),
                StatusIs(absl::StatusCode::kInvalidArgument, AllOf(HasSubstr("3_bad.txt"), HasSubstr(problem))))
        << problem;
  }
  EXPECT_THAT(ReadSemFile("/nonexistent/sem.txt"), StatusIs(absl::StatusCode::kNotFound));
}

}  // namespace
}  // namespace persona::data
