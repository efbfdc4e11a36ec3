// Every executable's --help lists its own flags (Abseil's default lists
// only flags of a file named like the binary: "No flags matched").
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "absl/time/time.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/subprocess.h"

namespace persona {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

struct Binary {
  const char* name;
  const char* own_flag;     // One of its flags.
  const char* shared_flag;  // Another, from a file outside main.cc, or nullptr.
};

class HelpTest : public ::testing::TestWithParam<Binary> {};

TEST_P(HelpTest, ListsTheBinarysFlags) {
  const Binary& binary = GetParam();
  testing::CommandResult help =
      testing::RunCommand({testing::BinaryDir() + "/" + binary.name, "--help"}, absl::Minutes(1));
  const std::string text = help.stdout_text + help.stderr_text;
  EXPECT_THAT(text, Not(HasSubstr("No flags matched"))) << binary.name;
  EXPECT_THAT(text, HasSubstr(std::string("--") + binary.own_flag)) << binary.name;
  if (binary.shared_flag != nullptr) {
    EXPECT_THAT(text, HasSubstr(std::string("--") + binary.shared_flag)) << binary.name;
  }
  EXPECT_THAT(text, Not(HasSubstr("--flagfile"))) << "Abseil's own flags belong to --helpfull";
}

INSTANTIATE_TEST_SUITE_P(Binaries, HelpTest,
                         ::testing::Values(Binary{"persona-bench", "sessions", "max_queue_delay_ms"},
                                           Binary{"persona-train", "stage1_steps", "data"},
                                           Binary{"persona-eval", "fgd_model", "data"},
                                           Binary{"persona-import", "in", nullptr},
                                           Binary{"persona-server", "log_level", "port"},
                                           Binary{"persona-client", "server", "profile"}),
                         [](const ::testing::TestParamInfo<Binary>& info) {
                           std::string name = info.param.name;
                           for (char& c : name) {
                             if (c == '-') c = '_';
                           }
                           return name;
                         });

}  // namespace
}  // namespace persona
