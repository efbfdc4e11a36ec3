#include "core/data/phonemes.h"

#include <gtest/gtest.h>

#include <set>
#include <string>

namespace persona::data {
namespace {

TEST(PhonemesTest, HasSeventyOneDistinctClasses) {
  EXPECT_EQ(kNumPhones, 71);
  std::set<std::string> names;
  for (int i = 0; i < kNumPhones; ++i) {
    names.insert(PhoneName(i));
    EXPECT_EQ(PhoneIndex(PhoneName(i)), i) << PhoneName(i);
  }
  EXPECT_EQ(names.size(), 71u);
  EXPECT_STREQ(PhoneName(kSilencePhone), "sil");
  EXPECT_STREQ(PhoneName(kSpokenNoisePhone), "spn");
  EXPECT_STREQ(PhoneName(71), "");
  EXPECT_STREQ(PhoneName(-1), "");
}

TEST(PhonemesTest, MapsMfaLabels) {
  EXPECT_EQ(PhoneIndex("AA0"), 0);
  EXPECT_EQ(PhoneIndex("AA2"), 2);
  EXPECT_EQ(PhoneIndex("AH1"), PhoneIndex("AH0") + 1);
  EXPECT_EQ(PhoneIndex("UW2"), 44);
  EXPECT_EQ(PhoneIndex("B"), 45);
  EXPECT_EQ(PhoneIndex("ZH"), 68);
  EXPECT_EQ(PhoneIndex("ah0"), PhoneIndex("AH0"));
  for (const char* silence : {"", "sil", "SIL", "sp", " "}) EXPECT_EQ(PhoneIndex(silence), kSilencePhone) << silence;
  EXPECT_EQ(PhoneIndex("spn"), kSpokenNoisePhone);
  EXPECT_EQ(PhoneIndex("<unk>"), kSpokenNoisePhone);
  // Not guessed: a vowel without stress, a non-ARPABET label.
  EXPECT_EQ(PhoneIndex("AH"), -1);
  EXPECT_EQ(PhoneIndex("AH3"), -1);
  EXPECT_EQ(PhoneIndex("xyz"), -1);
}

}  // namespace
}  // namespace persona::data
