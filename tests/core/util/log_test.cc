#include "core/util/log.h"

#include <gtest/gtest.h>

// The usage line of log.h, outside namespace persona, as a caller writes it.
TEST(LogUsageTest, TheHeadersExampleCompilesAndLogs) {
  const std::string id = "s-42";
  ::testing::internal::CaptureStderr();
  PERSONA_LOG(Info) << "session started" << persona::LogField("session", id);
  const std::string out = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(out.find("msg=\"session started\" session=s-42"), std::string::npos) << out;
}

namespace persona {
namespace {

TEST(LogfmtValueTest, LeavesPlainTokensBare) { EXPECT_EQ(LogfmtValue("abc-123"), "abc-123"); }

TEST(LogfmtValueTest, QuotesSpacesQuotesAndEquals) {
  EXPECT_EQ(LogfmtValue("two words"), "\"two words\"");
  EXPECT_EQ(LogfmtValue("a=b"), "\"a=b\"");
  EXPECT_EQ(LogfmtValue("say \"hi\""), "\"say \\\"hi\\\"\"");
  EXPECT_EQ(LogfmtValue(""), "\"\"");
}

TEST(LogLevelTest, ParsesNamesCaseInsensitively) {
  LogLevel level = LogLevel::kInfo;
  ASSERT_TRUE(ParseLogLevel("WARNING", &level));
  EXPECT_EQ(level, LogLevel::kWarning);
  EXPECT_FALSE(ParseLogLevel("verbose", &level));
}

TEST(LogLineTest, WritesOneStructuredLineToStderr) {
  ::testing::internal::CaptureStderr();
  PERSONA_LOG(Info) << "hello " << 42 << LogField("session", "s-1")
                    << LogField("ok", true);
  const std::string out = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(out.find("level=info"), std::string::npos) << out;
  EXPECT_NE(out.find("msg=\"hello 42\""), std::string::npos) << out;
  EXPECT_NE(out.find("session=s-1 ok=true\n"), std::string::npos) << out;
  EXPECT_EQ(out.find('\n'), out.size() - 1) << "exactly one line: " << out;
}

TEST(LogLineTest, DropsLinesBelowMinimumLevel) {
  SetMinLogLevel(LogLevel::kWarning);
  ::testing::internal::CaptureStderr();
  PERSONA_LOG(Info) << "hidden";
  PERSONA_LOG(Error) << "shown";
  const std::string out = ::testing::internal::GetCapturedStderr();
  SetMinLogLevel(LogLevel::kInfo);
  EXPECT_EQ(out.find("hidden"), std::string::npos);
  EXPECT_NE(out.find("shown"), std::string::npos);
}

}  // namespace
}  // namespace persona
