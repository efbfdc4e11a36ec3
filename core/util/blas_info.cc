#include "core/util/blas_info.h"

#include <dlfcn.h>
#include <limits.h>
#include <stdlib.h>

#include <fstream>
#include <string>

#include "absl/strings/match.h"

namespace persona {
namespace {

// Finds the first mapped file whose name contains `needle`.
std::string FindMappedLibrary(const std::string& needle) {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line)) {
    const size_t slash = line.find('/');
    if (slash == std::string::npos) continue;
    const std::string path = line.substr(slash);
    if (absl::StrContains(path, needle)) {
      char resolved[PATH_MAX];
      if (realpath(path.c_str(), resolved) != nullptr) return resolved;
      return path;
    }
  }
  return "";
}

}  // namespace

BlasInfo DetectBlas() {
  BlasInfo info;
  info.library_path = FindMappedLibrary("libblas.so");
  if (info.library_path.empty()) info.library_path = FindMappedLibrary("openblas");
  if (info.library_path.empty()) info.library_path = FindMappedLibrary("libmkl");

  using ConfigFn = char* (*)();
  using ThreadsFn = int (*)();
  if (auto config = reinterpret_cast<ConfigFn>(dlsym(RTLD_DEFAULT, "openblas_get_config"))) {
    info.vendor = "openblas";
    info.config = config();
    if (auto threads = reinterpret_cast<ThreadsFn>(
            dlsym(RTLD_DEFAULT, "openblas_get_num_threads"))) {
      info.threads = threads();
    }
  } else if (dlsym(RTLD_DEFAULT, "MKL_Get_Max_Threads") != nullptr) {
    info.vendor = "mkl";
  } else if (dlsym(RTLD_DEFAULT, "bli_info_get_version_str") != nullptr) {
    info.vendor = "blis";
  } else if (absl::StrContains(info.library_path, "/blas/")) {
    // Debian installs the Netlib reference BLAS under .../blas/libblas.so.3.
    info.vendor = "reference";
  } else {
    info.vendor = "unknown";
  }
  info.optimized = info.vendor == "openblas" || info.vendor == "mkl" ||
                   info.vendor == "blis";
  return info;
}

bool SetBlasThreads(int threads) {
  using SetThreadsFn = void (*)(int);
  if (auto set = reinterpret_cast<SetThreadsFn>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) {
    set(threads);
    return true;
  }
  return false;
}

}  // namespace persona
