// Fuzzes the .npz (zip) and .npy parsers: any input must give a status,
// never a crash, and every archive we accept must survive a write/read
// round trip unchanged.
#include <cstddef>
#include <cstdint>

#include "core/util/npy.h"
#include "tests/fuzz/fuzz_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view bytes(reinterpret_cast<const char*>(data), size);
  if (auto array = persona::ParseNpy(bytes, "fuzz.npy"); array.ok()) {
    auto again = persona::ParseNpy(persona::SerializeNpy(*array), "again.npy");
    PERSONA_FUZZ_CHECK(again.ok() && again->data == array->data && again->shape == array->shape);
    (void)array->ToFloats();
    (void)array->ToString();
  }
  auto npz = persona::ReadNpzBytes(bytes, "fuzz.npz");
  if (!npz.ok()) return 0;
  for (const auto& [name, array] : *npz) {
    (void)array.ToDoubles();
    (void)array.ToInt64s();
    (void)array.ToString();
  }
  auto written = persona::WriteNpzBytes(*npz);
  PERSONA_FUZZ_CHECK(written.ok());
  auto reread = persona::ReadNpzBytes(*written, "rewritten.npz");
  PERSONA_FUZZ_CHECK(reread.ok() && reread->size() == npz->size());
  for (const auto& [name, array] : *npz) {
    const auto it = reread->find(name);
    PERSONA_FUZZ_CHECK(it != reread->end() && it->second.data == array.data && it->second.shape == array.shape);
  }
  return 0;
}
