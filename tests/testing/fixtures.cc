#include "tests/testing/fixtures.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <vector>

namespace persona::testing {

std::optional<std::string> Beat2FixtureDir() {
  namespace fs = std::filesystem;
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("PERSONA_FIXTURES"); env != nullptr && *env != '\0') {
    candidates.emplace_back(env);
  }
  candidates.push_back(fs::path(PERSONA_SOURCE_DIR) / ".." / "shared" / "fixtures" / "beat2");
  for (const fs::path& dir : candidates) {
    std::error_code error;
    if (fs::is_directory(dir, error)) return fs::canonical(dir, error).string();
  }
  return std::nullopt;
}

std::optional<std::string> Beat2Fixture(const std::string& name) {
  auto dir = Beat2FixtureDir();
  if (!dir) return std::nullopt;
  const std::filesystem::path path = std::filesystem::path(*dir) / name;
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error)) return std::nullopt;
  return path.string();
}

std::string SourcePath(const std::string& relative) {
  return (std::filesystem::path(PERSONA_SOURCE_DIR) / relative).string();
}

std::string BinaryDir() { return PERSONA_BINARY_DIR; }

std::string MakeTempDir(const std::string& name) {
  const char* base = std::getenv("TEST_TMPDIR");
  std::filesystem::path root = base != nullptr ? base : std::filesystem::temp_directory_path();
  std::filesystem::path dir =
      root / ("persona_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace persona::testing
