// Locating test data: the real BEAT2 fixtures (never committed) and the
// project's own files.
//
// The BEAT2 fixtures are read from $PERSONA_FIXTURES or, failing that, from
// ../shared/fixtures/beat2 beside the source tree. Tests that need them call
// PERSONA_REQUIRE_FIXTURE and are skipped with a clear message where absent.
#ifndef PERSONA_TESTS_TESTING_FIXTURES_H_
#define PERSONA_TESTS_TESTING_FIXTURES_H_

#include <gtest/gtest.h>

#include <optional>
#include <string>

namespace persona::testing {

// Directory holding the BEAT2 fixture files, or nullopt when absent.
std::optional<std::string> Beat2FixtureDir();

// Full path of the fixture `name`, or nullopt when it is absent.
std::optional<std::string> Beat2Fixture(const std::string& name);

// Absolute path of `relative` inside the source tree.
std::string SourcePath(const std::string& relative);

// Directory of the built executables (persona-server, persona-client...).
std::string BinaryDir();

// A fresh empty directory under the test's temporary directory.
std::string MakeTempDir(const std::string& name);

}  // namespace persona::testing

// Declares `var` as the fixture's path or skips the test.
#define PERSONA_REQUIRE_FIXTURE(var, name)                                      \
  std::string var;                                                              \
  if (auto persona_fixture = ::persona::testing::Beat2Fixture(name)) {          \
    var = *persona_fixture;                                                     \
  } else {                                                                      \
    GTEST_SKIP() << "BEAT2 fixture " << (name)                                 \
                 << " not found: set PERSONA_FIXTURES or place the shared "    \
                    "fixtures at ../shared/fixtures/beat2";                    \
  }

#endif  // PERSONA_TESTS_TESTING_FIXTURES_H_
