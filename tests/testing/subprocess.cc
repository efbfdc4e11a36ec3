#include "tests/testing/subprocess.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>

#include "absl/strings/match.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"

namespace persona::testing {

Subprocess::Subprocess(const std::vector<std::string>& argv, bool capture_stdout) {
  int err_pipe[2];
  int out_pipe[2] = {-1, -1};
  if (pipe(err_pipe) != 0) std::abort();
  if (capture_stdout && pipe(out_pipe) != 0) std::abort();
  pid_ = fork();
  if (pid_ == 0) {
    // The test binary may have blocked signals; the child must not inherit it.
    sigset_t all;
    sigemptyset(&all);
    sigprocmask(SIG_SETMASK, &all, nullptr);
    dup2(err_pipe[1], STDERR_FILENO);
    close(err_pipe[0]);
    close(err_pipe[1]);
    if (capture_stdout) {
      dup2(out_pipe[1], STDOUT_FILENO);
      close(out_pipe[0]);
      close(out_pipe[1]);
    }
    std::vector<char*> args;
    for (const std::string& arg : argv) args.push_back(const_cast<char*>(arg.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  close(err_pipe[1]);
  stderr_fd_ = err_pipe[0];
  if (capture_stdout) {
    close(out_pipe[1]);
    stdout_fd_ = out_pipe[0];
  }
}

Subprocess::~Subprocess() {
  if (!exit_code_.has_value() && pid_ > 0) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  if (stderr_fd_ >= 0) close(stderr_fd_);
  if (stdout_fd_ >= 0) close(stdout_fd_);
}

std::optional<std::string> Subprocess::ReadStderrLine(absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (true) {
    const size_t newline = pending_.find('\n');
    if (newline != std::string::npos) {
      std::string line = pending_.substr(0, newline);
      pending_.erase(0, newline + 1);
      lines_.push_back(line);
      return line;
    }
    const int64_t remaining_ms = absl::ToInt64Milliseconds(deadline - absl::Now());
    if (remaining_ms <= 0) return std::nullopt;
    pollfd fd{stderr_fd_, POLLIN, 0};
    if (poll(&fd, 1, static_cast<int>(remaining_ms)) <= 0) return std::nullopt;
    char buffer[4096];
    const ssize_t n = read(stderr_fd_, buffer, sizeof(buffer));
    if (n <= 0) return std::nullopt;
    pending_.append(buffer, static_cast<size_t>(n));
  }
}

std::optional<std::string> Subprocess::WaitForStderr(const std::string& needle,
                                                     absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (absl::Now() < deadline) {
    auto line = ReadStderrLine(deadline - absl::Now());
    if (!line) return std::nullopt;
    if (absl::StrContains(*line, needle)) return line;
  }
  return std::nullopt;
}

std::string Subprocess::ReadAllStdout() {
  std::string out;
  if (stdout_fd_ < 0) return out;
  char buffer[65536];
  ssize_t n;
  while ((n = read(stdout_fd_, buffer, sizeof(buffer))) > 0) out.append(buffer, n);
  return out;
}

void Subprocess::Signal(int signal_number) {
  if (pid_ > 0 && !exit_code_.has_value()) kill(pid_, signal_number);
}

std::optional<int> Subprocess::Wait(absl::Duration timeout) {
  if (exit_code_.has_value()) return exit_code_;
  const absl::Time deadline = absl::Now() + timeout;
  while (true) {
    // Keep draining stderr so the child never blocks on a full pipe.
    char buffer[4096];
    pollfd fd{stderr_fd_, POLLIN, 0};
    if (poll(&fd, 1, 10) > 0) {
      const ssize_t n = read(stderr_fd_, buffer, sizeof(buffer));
      if (n > 0) pending_.append(buffer, static_cast<size_t>(n));
    }
    int status = 0;
    const pid_t done = waitpid(pid_, &status, WNOHANG);
    if (done == pid_) {
      exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      return exit_code_;
    }
    if (absl::Now() > deadline) return std::nullopt;
  }
}

CommandResult RunCommand(const std::vector<std::string>& argv, absl::Duration timeout) {
  Subprocess process(argv, /*capture_stdout=*/true);
  CommandResult result;
  result.stdout_text = process.ReadAllStdout();
  auto code = process.Wait(timeout);
  while (auto line = process.ReadStderrLine(absl::Milliseconds(10))) {
  }
  result.stderr_text = absl::StrJoin(process.stderr_lines(), "\n");
  result.exit_code = code.value_or(-1);
  return result;
}

}  // namespace persona::testing
