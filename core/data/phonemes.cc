#include "core/data/phonemes.h"

#include <array>
#include <string>

#include "absl/strings/ascii.h"

namespace persona::data {
namespace {

constexpr const char* kVowels[kNumVowels] = {"AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER",
                                             "EY", "IH", "IY", "OW", "OY", "UH", "UW"};
constexpr const char* kConsonants[kNumConsonants] = {"B", "CH", "D",  "DH", "F", "G", "HH", "JH",
                                                     "K", "L",  "M",  "N",  "NG", "P", "R", "S",
                                                     "SH", "T", "TH", "V",  "W", "Y", "Z", "ZH"};

const std::array<std::string, kNumPhones>& PhoneNames() {
  static const std::array<std::string, kNumPhones>* const names = [] {
    auto* result = new std::array<std::string, kNumPhones>();
    int index = 0;
    for (const char* vowel : kVowels) {
      for (char stress : {'0', '1', '2'}) (*result)[index++] = std::string(vowel) + stress;
    }
    for (const char* consonant : kConsonants) (*result)[index++] = consonant;
    (*result)[kSilencePhone] = "sil";
    (*result)[kSpokenNoisePhone] = "spn";
    return result;
  }();
  return *names;
}

}  // namespace

int PhoneIndex(absl::string_view label) {
  const std::string upper = absl::AsciiStrToUpper(absl::StripAsciiWhitespace(label));
  if (upper.empty() || upper == "SIL" || upper == "SP") return kSilencePhone;
  if (upper == "SPN" || upper == "<UNK>") return kSpokenNoisePhone;
  const std::array<std::string, kNumPhones>& names = PhoneNames();
  for (int i = 0; i < kNumStressedPhones; ++i) {
    if (names[i] == upper) return i;
  }
  return -1;
}

const char* PhoneName(int index) {
  return index >= 0 && index < kNumPhones ? PhoneNames()[index].c_str() : "";
}

}  // namespace persona::data
