// gMock matchers for absl::Status and absl::StatusOr<T>.
//
// Debian's Abseil is not built with its test helpers, so absl::status_matchers
// is not available; these cover what the suite needs:
//   EXPECT_THAT(status, IsOk());
//   EXPECT_THAT(statusor, StatusIs(absl::StatusCode::kInvalidArgument,
//                                  HasSubstr("sample rate")));
#ifndef PERSONA_TESTS_TESTING_STATUS_MATCHERS_H_
#define PERSONA_TESTS_TESTING_STATUS_MATCHERS_H_

#include <gmock/gmock.h>

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace persona::testing {

inline const absl::Status& GetStatus(const absl::Status& status) { return status; }
template <typename T>
const absl::Status& GetStatus(const absl::StatusOr<T>& status_or) {
  return status_or.status();
}

MATCHER(IsOk, "is OK") {
  const absl::Status& status = GetStatus(arg);
  if (!status.ok()) *result_listener << "status is " << status.ToString();
  return status.ok();
}

MATCHER_P(StatusIs, code, "has code " + ::testing::PrintToString(code)) {
  const absl::Status& status = GetStatus(arg);
  *result_listener << "status is " << status.ToString();
  return status.code() == code;
}

MATCHER_P2(StatusIs, code, message_matcher,
           "has code " + ::testing::PrintToString(code) + " and a matching message") {
  const absl::Status& status = GetStatus(arg);
  *result_listener << "status is " << status.ToString();
  return status.code() == code &&
         ::testing::Matches(message_matcher)(std::string(status.message()));
}

}  // namespace persona::testing

#define PERSONA_ASSERT_OK(expr) ASSERT_THAT((expr), ::persona::testing::IsOk())
#define PERSONA_EXPECT_OK(expr) EXPECT_THAT((expr), ::persona::testing::IsOk())

// PERSONA_ASSERT_OK_AND_ASSIGN(auto x, StatusOrExpr()).
#define PERSONA_ASSERT_OK_AND_ASSIGN(lhs, expr)                              \
  PERSONA_ASSERT_OK_AND_ASSIGN_IMPL(                                         \
      PERSONA_TEST_CONCAT(persona_test_statusor_, __LINE__), lhs, expr)
#define PERSONA_TEST_CONCAT_INNER(a, b) a##b
#define PERSONA_TEST_CONCAT(a, b) PERSONA_TEST_CONCAT_INNER(a, b)
#define PERSONA_ASSERT_OK_AND_ASSIGN_IMPL(statusor, lhs, expr) \
  auto statusor = (expr);                                      \
  ASSERT_TRUE(statusor.ok()) << statusor.status().ToString();  \
  lhs = std::move(statusor).value()

#endif  // PERSONA_TESTS_TESTING_STATUS_MATCHERS_H_
