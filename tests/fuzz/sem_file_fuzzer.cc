// Fuzzes the BEAT2 sem TSV parser and the per-frame labelling.
#include <cstddef>
#include <cstdint>

#include "core/data/sem_file.h"
#include "tests/fuzz/fuzz_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace persona::data;
  auto segments = ParseSemFile(absl::string_view(reinterpret_cast<const char*>(data), size), "fuzz.txt");
  if (!segments.ok()) return 0;
  const SemFrameLabels labels = FrameSemantics(*segments, 64, 30);
  for (size_t i = 0; i < labels.category.size(); ++i) {
    PERSONA_FUZZ_CHECK(labels.category[i] >= 0 && labels.category[i] < kNumSemanticCategories);
    PERSONA_FUZZ_CHECK(labels.intensity[i] >= 0.0f && labels.intensity[i] <= 1.0f);
  }
  return 0;
}
