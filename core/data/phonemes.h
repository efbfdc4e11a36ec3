// The 71 phone classes for PersonaGest's phoneme-prediction loss: the 69
// stressed ARPABET phones of Montreal Forced Aligner's english_us_arpa model
// (15 vowels x stress 0/1/2, then 24 consonants), silence and spoken noise.
// Constant tables; thread-safe.
#ifndef PERSONA_CORE_DATA_PHONEMES_H_
#define PERSONA_CORE_DATA_PHONEMES_H_

#include "absl/strings/string_view.h"

namespace persona::data {

inline constexpr int kNumVowels = 15;
inline constexpr int kNumConsonants = 24;
inline constexpr int kNumStressedPhones = kNumVowels * 3 + kNumConsonants;  // 69
inline constexpr int kSilencePhone = kNumStressedPhones;                    // 69
inline constexpr int kSpokenNoisePhone = kNumStressedPhones + 1;            // 70
inline constexpr int kNumPhones = kNumStressedPhones + 2;                   // 71

// Class of an MFA phone label: "AH0" -> a vowel class, "B" -> a consonant,
// "", "sil", "sp" -> kSilencePhone, "spn" (and "<unk>") -> kSpokenNoisePhone.
// Case-insensitive. -1 for anything else, including a vowel without its
// stress digit: such labels are not guessed (the loss ignores -1).
int PhoneIndex(absl::string_view label);

// The canonical label of class `index` ("AA0", ..., "ZH", "sil", "spn"), or
// "" when out of range.
const char* PhoneName(int index);

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_PHONEMES_H_
