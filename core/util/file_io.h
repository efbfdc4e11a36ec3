// Whole-file reads and writes returning absl::Status, for the small data
// files of this project (npz, TextGrid, sem, csv). Thread-compatible: the
// functions share no state.
#ifndef PERSONA_CORE_UTIL_FILE_IO_H_
#define PERSONA_CORE_UTIL_FILE_IO_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace persona {

// The bytes of the file at `path`. NOT_FOUND when it does not exist,
// INVALID_ARGUMENT when it is a directory, otherwise INTERNAL for I/O errors;
// every message starts with the path.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);

// Writes `contents` to `path` through a temporary file renamed into place, so
// readers never see a half-written file. Errors name the path.
absl::Status WriteStringToFile(const std::string& path,
                               absl::string_view contents);

// OK when WriteStringToFile(path, ...) could create the file: `path` is not
// a directory and its directory exists and is writable. Errors name the
// path; checked before long work whose result goes there.
absl::Status CheckWritableFile(const std::string& path);

// The last component of `path` ("a/b/2_scott.npz" -> "2_scott.npz").
absl::string_view Basename(absl::string_view path);

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_FILE_IO_H_
