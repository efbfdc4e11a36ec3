// Constructed audio for the metric tests, whose answers are known.
#ifndef PERSONA_TESTS_CORE_TRAIN_TEST_SIGNALS_H_
#define PERSONA_TESTS_CORE_TRAIN_TEST_SIGNALS_H_

#include <random>
#include <vector>

namespace persona::train::testing {

// 16 kHz silence with a faint noise floor and 20 ms bursts of noise at
// `times` (seconds): onsets exactly where they are put.
inline std::vector<float> ClickTrack(double seconds, const std::vector<double>& times) {
  constexpr int kRate = 16000;
  std::mt19937 random(3);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  std::vector<float> samples(static_cast<size_t>(seconds * kRate));
  for (float& s : samples) s = 1e-4f * noise(random);
  for (double t : times) {
    const size_t first = static_cast<size_t>(t * kRate);
    for (size_t i = first; i < first + kRate / 50 && i < samples.size(); ++i) samples[i] += 0.3f * noise(random);
  }
  return samples;
}

}  // namespace persona::train::testing

#endif  // PERSONA_TESTS_CORE_TRAIN_TEST_SIGNALS_H_
