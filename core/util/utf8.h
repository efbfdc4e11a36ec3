// UTF-8 encoding of Unicode code points, shared by the npy '<U' strings
// (UTF-32) and the TextGrid reader (UTF-16). Pure functions; thread-safe.
#ifndef PERSONA_CORE_UTIL_UTF8_H_
#define PERSONA_CORE_UTIL_UTF8_H_

#include <cstdint>
#include <string>

namespace persona {

// Appends `code_point` as UTF-8; surrogates and values past U+10FFFF become
// U+FFFD.
inline void AppendUtf8(uint32_t code_point, std::string* out) {
  if (code_point > 0x10FFFF || (code_point >= 0xD800 && code_point <= 0xDFFF)) code_point = 0xFFFD;
  if (code_point < 0x80) {
    out->push_back(static_cast<char>(code_point));
  } else if (code_point < 0x800) {
    out->push_back(static_cast<char>(0xC0 | (code_point >> 6)));
    out->push_back(static_cast<char>(0x80 | (code_point & 0x3F)));
  } else if (code_point < 0x10000) {
    out->push_back(static_cast<char>(0xE0 | (code_point >> 12)));
    out->push_back(static_cast<char>(0x80 | ((code_point >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (code_point & 0x3F)));
  } else {
    out->push_back(static_cast<char>(0xF0 | (code_point >> 18)));
    out->push_back(static_cast<char>(0x80 | ((code_point >> 12) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | ((code_point >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (code_point & 0x3F)));
  }
}

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_UTF8_H_
