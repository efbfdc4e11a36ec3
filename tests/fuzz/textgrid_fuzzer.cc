// Fuzzes the TextGrid parser (long, short, UTF-16) and the frame lookup; an
// accepted grid must re-parse from its serialisation.
#include <cstddef>
#include <cstdint>

#include "core/data/textgrid.h"
#include "tests/fuzz/fuzz_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace persona::data;
  auto grid = ParseTextGrid(absl::string_view(reinterpret_cast<const char*>(data), size), "fuzz.TextGrid");
  if (!grid.ok()) return 0;
  for (const TextGridTier& tier : grid->tiers) (void)FrameLabels(tier, 64, 30, "?");
  auto again = ParseTextGrid(SerializeTextGrid(*grid), "again.TextGrid");
  PERSONA_FUZZ_CHECK(again.ok() && again->tiers.size() == grid->tiers.size());
  for (size_t t = 0; t < grid->tiers.size(); ++t) {
    PERSONA_FUZZ_CHECK(again->tiers[t].intervals.size() == grid->tiers[t].intervals.size());
    PERSONA_FUZZ_CHECK(again->tiers[t].name == grid->tiers[t].name);
  }
  return 0;
}
