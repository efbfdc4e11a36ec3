#include "core/data/textgrid.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::data {
namespace {

using ::persona::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr char kLong[] = R"(File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0 
xmax = 2.5 
tiers? <exists> 
size = 2 
item []: 
    item [1]:
        class = "IntervalTier" 
        name = "words" 
        xmin = 0 
        xmax = 2.5 
        intervals: size = 3 
        intervals [1]:
            xmin = 0 
            xmax = 0.5 
            text = "" 
        intervals [2]:
            xmin = 0.5 
            xmax = 1.25 
            text = "say ""hi""" 
        intervals [3]:
            xmin = 1.25 
            xmax = 2.5 
            text = "there" 
    item [2]:
        class = "TextTier" 
        name = "beats" 
        xmin = 0 
        xmax = 2.5 
        points: size = 1 
        points [1]:
            number = 0.75 
            mark = "b" 
)";

constexpr char kShort[] = R"(File type = "ooTextFile"
Object class = "TextGrid"

0
2.5
<exists>
2
"IntervalTier"
"words"
0
2.5
3
0
0.5
""
0.5
1.25
"say ""hi"""
1.25
2.5
"there"
"TextTier"
"beats"
0
2.5
1
0.75
"b"
)";

void ExpectSampleGrid(const TextGrid& grid) {
  EXPECT_EQ(grid.xmax, 2.5);
  ASSERT_EQ(grid.tiers.size(), 2u);
  const TextGridTier& words = grid.tiers[0];
  EXPECT_EQ(words.name, "words");
  EXPECT_TRUE(words.is_interval_tier);
  ASSERT_EQ(words.intervals.size(), 3u);
  EXPECT_EQ(words.intervals[1].text, "say \"hi\"");
  EXPECT_EQ(words.intervals[1].xmin, 0.5);
  EXPECT_EQ(words.intervals[1].xmax, 1.25);
  const TextGridTier& beats = grid.tiers[1];
  EXPECT_FALSE(beats.is_interval_tier);
  ASSERT_EQ(beats.intervals.size(), 1u);
  EXPECT_EQ(beats.intervals[0].xmin, 0.75);
  EXPECT_EQ(beats.intervals[0].text, "b");
  EXPECT_EQ(grid.FindTier("WORDS"), &grid.tiers[0]);
  EXPECT_EQ(grid.FindTier("phones"), nullptr);
}

TEST(TextGridTest, ParsesTheLongFormat) {
  PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid grid, ParseTextGrid(kLong, "long.TextGrid"));
  ExpectSampleGrid(grid);
}

TEST(TextGridTest, ParsesTheShortFormat) {
  PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid grid, ParseTextGrid(kShort, "short.TextGrid"));
  ExpectSampleGrid(grid);
}

TEST(TextGridTest, SerializeRoundTrips) {
  PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid grid, ParseTextGrid(kLong, "long.TextGrid"));
  PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid back, ParseTextGrid(SerializeTextGrid(grid), "again.TextGrid"));
  ExpectSampleGrid(back);
}

TEST(TextGridTest, DecodesUtf8AndUtf16ByteOrderMarks) {
  PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid utf8, ParseTextGrid(std::string("\xEF\xBB\xBF") + kShort, "bom.TextGrid"));
  ExpectSampleGrid(utf8);
  // Praat writes UTF-16 for non-ASCII text, e.g. "caf\u00e9" and an emoji.
  std::string text = kShort;
  text.replace(text.find("\"there\""), 7, "\"caf\xC3\xA9 \xF0\x9F\x98\x80\"");
  std::u32string wide;
  for (size_t i = 0; i < text.size();) {
    const unsigned char c = text[i];
    char32_t cp;
    int extra;
    if (c < 0x80) {
      cp = c;
      extra = 0;
    } else if ((c & 0xE0) == 0xC0) {
      cp = c & 0x1F;
      extra = 1;
    } else if ((c & 0xF0) == 0xE0) {
      cp = c & 0x0F;
      extra = 2;
    } else {
      cp = c & 0x07;
      extra = 3;
    }
    for (int k = 1; k <= extra; ++k) cp = (cp << 6) | (static_cast<unsigned char>(text[i + k]) & 0x3F);
    wide.push_back(cp);
    i += 1 + extra;
  }
  for (bool little : {true, false}) {
    std::string utf16 = little ? "\xFF\xFE" : "\xFE\xFF";
    auto unit = [&](uint16_t u) {
      const char lo = static_cast<char>(u & 0xFF), hi = static_cast<char>(u >> 8);
      utf16.push_back(little ? lo : hi);
      utf16.push_back(little ? hi : lo);
    };
    for (char32_t cp : wide) {
      if (cp >= 0x10000) {
        unit(static_cast<uint16_t>(0xD800 + ((cp - 0x10000) >> 10)));
        unit(static_cast<uint16_t>(0xDC00 + ((cp - 0x10000) & 0x3FF)));
      } else {
        unit(static_cast<uint16_t>(cp));
      }
    }
    PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid grid, ParseTextGrid(utf16, "utf16.TextGrid"));
    EXPECT_EQ(grid.tiers[0].intervals[2].text, "caf\xC3\xA9 \xF0\x9F\x98\x80");
  }
}

TEST(TextGridTest, FrameLookupTakesTheFirstCoveringInterval) {
  PERSONA_ASSERT_OK_AND_ASSIGN(TextGrid grid, ParseTextGrid(kLong, "long.TextGrid"));
  const TextGridTier& words = grid.tiers[0];
  EXPECT_EQ(words.IntervalAt(0.5), 0);  // Boundary: the first interval wins.
  EXPECT_EQ(words.IntervalAt(0.51), 1);
  EXPECT_EQ(words.IntervalAt(2.5), 2);
  EXPECT_EQ(words.IntervalAt(2.6), -1);
  const std::vector<std::string> labels = FrameLabels(words, 80, 30, "<none>");
  ASSERT_EQ(labels.size(), 80u);
  EXPECT_EQ(labels[0], "");
  EXPECT_EQ(labels[15], "");  // t = 0.5 exactly.
  EXPECT_EQ(labels[16], "say \"hi\"");
  EXPECT_EQ(labels[75], "there");  // t = 2.5.
  EXPECT_EQ(labels[76], "<none>");
  // Unsorted intervals still give the first match, as the BEAT2 loader does.
  TextGridTier unsorted = words;
  std::swap(unsorted.intervals[0], unsorted.intervals[2]);
  const std::vector<std::string> unsorted_labels = FrameLabels(unsorted, 80, 30, "<none>");
  for (int i = 0; i < 80; ++i) {
    const int index = unsorted.IntervalAt(i / 30.0);
    EXPECT_EQ(unsorted_labels[i], index < 0 ? "<none>" : unsorted.intervals[index].text) << i;
  }
}

TEST(TextGridTest, MalformedFilesAreErrorsNamingFileAndLine) {
  struct Case {
    std::string text;
    std::string problem;
  };
  std::string swapped = kLong;
  swapped.replace(swapped.find("xmax = 1.25"), 11, "xmax = 0.25");
  std::string huge_count = kShort;
  huge_count.replace(huge_count.find("\n3\n"), 3, "\n3000000\n");
  std::string bad_class = kShort;
  bad_class.replace(bad_class.find("\"TextTier\""), 10, "\"Polygon\"");
  std::string bad_number = kLong;
  bad_number.replace(bad_number.find("xmin = 0.5"), 10, "xmin = 0.5.5");
  const std::vector<Case> cases = {
      {"", "file ends before the file type"},
      {"File type = \"ooTextFile\"\nObject class = \"Pitch 1\"\n", "not a TextGrid"},
      {std::string(kShort).substr(0, std::string(kShort).find("\"there\"")), "line 12: the interval count 3 is not a count"},
      {swapped, "line 22: interval 2 of tier 'words' has xmin 0.5 > xmax 0.25"},
      {huge_count, "not a count the file can hold"},
      {bad_class, "unknown tier class 'Polygon'"},
      {bad_number, "line 20: expected an interval xmin as a finite number, got '0.5.5'"},
      {"File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n0\n2\n<exists>\n1\n\"IntervalTier\"\n\"w",
       "line 8: unterminated string"},
      {"File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n0\n1e999\n", "line 4: expected the TextGrid xmax as a finite number"},
  };
  for (const Case& c : cases) {
    EXPECT_THAT(ParseTextGrid(c.text, "7_bad.TextGrid"),
                StatusIs(absl::StatusCode::kInvalidArgument, AllOf(HasSubstr("7_bad.TextGrid"), HasSubstr(c.problem))))
        << c.problem;
  }
  EXPECT_THAT(ReadTextGridFile("/nonexistent/a.TextGrid"), StatusIs(absl::StatusCode::kNotFound));
}

}  // namespace
}  // namespace persona::data
