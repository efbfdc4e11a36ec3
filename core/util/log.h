// Structured logging in logfmt ("ts=... level=info msg=\"...\" key=value").
//
//   PERSONA_LOG(Info) << "session started" << persona::LogField("session", id);
//
// (inside namespace persona, plain LogField).
//
// A line is assembled in the LogLine object and written to stderr with one
// write() when the statement ends, so lines from different threads never
// interleave. Thread-safe. Never log audio or other user content.
#ifndef PERSONA_CORE_UTIL_LOG_H_
#define PERSONA_CORE_UTIL_LOG_H_

#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace persona {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3 };

// Lines below `level` are dropped. Default kInfo. Thread-safe.
void SetMinLogLevel(LogLevel level);
LogLevel MinLogLevel();
// Parses "debug", "info", "warning" or "error".
bool ParseLogLevel(absl::string_view text, LogLevel* level);

// A key=value pair appended to a log line.
struct LogField {
  template <typename T>
  LogField(absl::string_view key, const T& value)
      : key(key), value(absl::StrCat(value)) {}
  LogField(absl::string_view key, absl::string_view value)
      : key(key), value(value) {}
  LogField(absl::string_view key, const char* value)
      : key(key), value(value) {}
  LogField(absl::string_view key, const std::string& value)
      : key(key), value(value) {}
  LogField(absl::string_view key, bool value)
      : key(key), value(value ? "true" : "false") {}
  std::string key;
  std::string value;
};

// One log line; see PERSONA_LOG. Not shared between threads.
class LogLine {
 public:
  LogLine(LogLevel level, const char* file, int line);
  LogLine(const LogLine&) = delete;
  LogLine& operator=(const LogLine&) = delete;
  ~LogLine();

  LogLine& operator<<(const LogField& field);
  template <typename T>
  LogLine& operator<<(const T& message_part) {
    absl::StrAppend(&message_, message_part);
    return *this;
  }

 private:
  LogLevel level_;
  const char* file_;
  int line_;
  std::string message_;
  std::string fields_;
};

// Quotes `value` for logfmt when it holds spaces, quotes or '='.
std::string LogfmtValue(absl::string_view value);

}  // namespace persona

#define PERSONA_LOG(level)                                          \
  if (::persona::LogLevel::k##level < ::persona::MinLogLevel()) {   \
  } else                                                            \
    ::persona::LogLine(::persona::LogLevel::k##level, __FILE__, __LINE__)

#endif  // PERSONA_CORE_UTIL_LOG_H_
