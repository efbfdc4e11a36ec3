#include "core/util/command_line.h"

#include <gtest/gtest.h>

namespace persona {
namespace {

TEST(CommandLineTest, HelpListsTheProjectsFlagsNotAbseils) {
  EXPECT_TRUE(IsProjectFlagFile("/src/persona/tools/bench/main.cc"));
  EXPECT_TRUE(IsProjectFlagFile("tools/common/data_flags.cc"));
  EXPECT_TRUE(IsProjectFlagFile("/src/persona/server/main.cc"));
  EXPECT_FALSE(IsProjectFlagFile("absl/flags/parse.cc"));
  EXPECT_FALSE(IsProjectFlagFile("/build/abseil-cpp/absl/flags/internal/usage.cc"));
}

}  // namespace
}  // namespace persona
