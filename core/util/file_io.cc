#include "core/util/file_io.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "absl/strings/str_cat.h"

namespace persona {

absl::StatusOr<std::string> ReadFileToString(const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is a directory, expected a file"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int saved_errno = errno;
    if (saved_errno == ENOENT) {
      return absl::NotFoundError(absl::StrCat(path, ": no such file"));
    }
    return absl::InternalError(
        absl::StrCat(path, ": cannot open: ", std::strerror(saved_errno)));
  }
  std::string contents;
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size > 0) {
    contents.resize(static_cast<size_t>(size));
    in.seekg(0, std::ios::beg);
    in.read(contents.data(), size);
  }
  if (in.bad() || (size > 0 && in.gcount() != size)) {
    return absl::InternalError(absl::StrCat(path, ": read failed"));
  }
  return contents;
}

absl::Status WriteStringToFile(const std::string& path,
                               absl::string_view contents) {
  const std::string temp_path =
      absl::StrCat(path, ".tmp.", static_cast<long>(::getpid()));
  {
    std::ofstream out(temp_path, std::ios::binary | std::ios::trunc);
    if (!out) {
      return absl::InternalError(absl::StrCat(
          path, ": cannot open for writing: ", std::strerror(errno)));
    }
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.flush();
    if (!out) {
      std::remove(temp_path.c_str());
      return absl::InternalError(absl::StrCat(path, ": write failed"));
    }
  }
  if (std::rename(temp_path.c_str(), path.c_str()) != 0) {
    const int saved_errno = errno;
    std::remove(temp_path.c_str());
    return absl::InternalError(
        absl::StrCat(path, ": rename failed: ", std::strerror(saved_errno)));
  }
  return absl::OkStatus();
}

absl::Status CheckWritableFile(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code error;
  if (fs::is_directory(path, error)) return absl::InvalidArgumentError(absl::StrCat(path, ": is a directory"));
  fs::path dir = fs::path(path).parent_path();
  if (dir.empty()) dir = ".";
  if (!fs::is_directory(dir, error)) return absl::NotFoundError(absl::StrCat(path, ": no directory ", dir.string()));
  if (::access(dir.c_str(), W_OK) != 0) {
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write into ", dir.string(), ": ",
                                                    std::strerror(errno)));
  }
  return absl::OkStatus();
}

absl::string_view Basename(absl::string_view path) {
  const size_t slash = path.find_last_of('/');
  return slash == absl::string_view::npos ? path : path.substr(slash + 1);
}

}  // namespace persona
