// A child process for end-to-end tests of the executables: started with
// fork/exec, its stderr captured line by line. Not thread-safe.
#ifndef PERSONA_TESTS_TESTING_SUBPROCESS_H_
#define PERSONA_TESTS_TESTING_SUBPROCESS_H_

#include <sys/types.h>

#include <optional>
#include <string>
#include <vector>

#include "absl/time/time.h"

namespace persona::testing {

class Subprocess {
 public:
  // Starts `argv[0]` with `argv`. stdout is inherited unless capture_stdout.
  explicit Subprocess(const std::vector<std::string>& argv, bool capture_stdout = false);
  Subprocess(const Subprocess&) = delete;
  Subprocess& operator=(const Subprocess&) = delete;
  // Kills the child if it still runs.
  ~Subprocess();

  // Next line of stderr, or nullopt on EOF or after `timeout`.
  std::optional<std::string> ReadStderrLine(absl::Duration timeout);
  // Reads stderr lines until one contains `needle`; returns it.
  std::optional<std::string> WaitForStderr(const std::string& needle, absl::Duration timeout);
  // All lines read so far.
  const std::vector<std::string>& stderr_lines() const { return lines_; }
  // Everything on stdout (only with capture_stdout), read to EOF.
  std::string ReadAllStdout();

  void Signal(int signal_number);
  // Waits for exit; returns the exit code, 128+signal if killed, or nullopt
  // after `timeout`.
  std::optional<int> Wait(absl::Duration timeout);

 private:
  pid_t pid_ = -1;
  int stderr_fd_ = -1;
  int stdout_fd_ = -1;
  std::string pending_;
  std::vector<std::string> lines_;
  std::optional<int> exit_code_;
};

// Runs a command to completion; returns its exit code and stdout.
struct CommandResult {
  int exit_code = -1;
  std::string stdout_text;
  std::string stderr_text;
};
CommandResult RunCommand(const std::vector<std::string>& argv, absl::Duration timeout);

}  // namespace persona::testing

#endif  // PERSONA_TESTS_TESTING_SUBPROCESS_H_
