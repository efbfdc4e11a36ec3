// Cross-checks against numpy: runs a Python snippet with /usr/bin/python3.
// Tests that need it call PERSONA_REQUIRE_NUMPY() and are skipped where
// python3 or numpy is missing. Not thread-safe (spawns processes).
#ifndef PERSONA_TESTS_CORE_NUMPY_RUNNER_H_
#define PERSONA_TESTS_CORE_NUMPY_RUNNER_H_

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "absl/time/time.h"
#include "tests/testing/subprocess.h"

namespace persona::testing {

inline constexpr char kPython[] = "/usr/bin/python3";

inline bool HaveNumpy() {
  static const bool have = RunCommand({kPython, "-c", "import numpy"}, absl::Seconds(60)).exit_code == 0;
  return have;
}

// Runs `script` with `args` as sys.argv[1:]; returns exit code and output.
inline CommandResult RunNumpy(const std::string& script, const std::vector<std::string>& args = {}) {
  std::vector<std::string> argv = {kPython, "-c", script};
  argv.insert(argv.end(), args.begin(), args.end());
  return RunCommand(argv, absl::Seconds(120));
}

}  // namespace persona::testing

#define PERSONA_REQUIRE_NUMPY()                                                   \
  if (!::persona::testing::HaveNumpy()) {                                        \
    GTEST_SKIP() << "/usr/bin/python3 with numpy is not available";             \
  }

#endif  // PERSONA_TESTS_CORE_NUMPY_RUNNER_H_
