// End-to-end checks of the persona-server executable itself: start-up log,
// health, and a clean exit on SIGTERM.
#include <signal.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/subprocess.h"

namespace persona {
namespace {

using ::testing::HasSubstr;

// Extracts the integer value of `key=` from a logfmt line.
int FieldInt(const std::string& line, const std::string& key) {
  const size_t at = line.find(key + "=");
  if (at == std::string::npos) return -1;
  const size_t begin = at + key.size() + 1;
  const size_t end = line.find(' ', begin);
  int value = -1;
  if (!absl::SimpleAtoi(line.substr(begin, end - begin), &value)) return -1;
  return value;
}

TEST(ServerBinaryTest, LogsPortsVersionBlasThreadsThenExitsCleanlyOnSigterm) {
  testing::Subprocess server(
      {testing::BinaryDir() + "/persona-server", "--port=0", "--metrics_port=0"});
  auto first = server.ReadStderrLine(absl::Seconds(120));
  ASSERT_TRUE(first.has_value()) << "server printed nothing";
  EXPECT_THAT(*first, HasSubstr("persona-server listening"));
  const int grpc_port = FieldInt(*first, "grpc_port");
  EXPECT_GT(grpc_port, 0) << *first;
  EXPECT_GT(FieldInt(*first, "metrics_port"), 0) << *first;
  EXPECT_THAT(*first, HasSubstr("version="));
  EXPECT_THAT(*first, HasSubstr("blas="));
  EXPECT_GT(FieldInt(*first, "torch_threads"), 0) << *first;

  const testing::CommandResult health = testing::RunCommand(
      {testing::BinaryDir() + "/persona-client", "health",
       absl::StrCat("--server=localhost:", grpc_port)},
      absl::Seconds(30));
  EXPECT_EQ(health.exit_code, 0) << health.stderr_text;
  EXPECT_THAT(health.stdout_text, HasSubstr("SERVING"));

  server.Signal(SIGTERM);
  auto code = server.Wait(absl::Seconds(60));
  ASSERT_TRUE(code.has_value()) << "server did not exit after SIGTERM";
  EXPECT_EQ(*code, 0);
}

}  // namespace
}  // namespace persona
