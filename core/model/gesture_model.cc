#include "core/model/gesture_model.h"

#include <cctype>

namespace persona::model {

int32_t HashWord(const std::string& word, int buckets) {
  uint32_t hash = 2166136261u;  // FNV-1a 32-bit offset basis.
  for (unsigned char c : word) {
    hash ^= static_cast<uint32_t>(std::tolower(c));
    hash *= 16777619u;
  }
  return 1 + static_cast<int32_t>(hash % static_cast<uint32_t>(buckets));
}

}  // namespace persona::model
