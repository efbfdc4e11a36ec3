// Status propagation macros for absl::Status / absl::StatusOr.
//
// Debian 12's Abseil (20220623) predates ABSL_RETURN_IF_ERROR and
// ABSL_ASSIGN_OR_RETURN, so the project carries these two; switch to the
// absl ones when the distribution's Abseil has them.
#ifndef PERSONA_CORE_UTIL_STATUS_MACROS_H_
#define PERSONA_CORE_UTIL_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

// Returns from the enclosing function if `expr` (an absl::Status) is not OK.
#define PERSONA_RETURN_IF_ERROR(expr)                  \
  do {                                                 \
    ::absl::Status persona_status_internal = (expr);   \
    if (!persona_status_internal.ok()) {               \
      return persona_status_internal;                  \
    }                                                  \
  } while (false)

#define PERSONA_STATUS_CONCAT_INNER(a, b) a##b
#define PERSONA_STATUS_CONCAT(a, b) PERSONA_STATUS_CONCAT_INNER(a, b)

// PERSONA_ASSIGN_OR_RETURN(lhs, expr): evaluates `expr` (an absl::StatusOr),
// returns its status on error, else moves the value into `lhs`, which may be
// a declaration ("auto x") or an existing variable.
#define PERSONA_ASSIGN_OR_RETURN(lhs, expr)                                  \
  PERSONA_ASSIGN_OR_RETURN_IMPL(                                             \
      PERSONA_STATUS_CONCAT(persona_statusor_internal_, __LINE__), lhs, expr)

#define PERSONA_ASSIGN_OR_RETURN_IMPL(statusor, lhs, expr) \
  auto statusor = (expr);                                  \
  if (!statusor.ok()) {                                    \
    return std::move(statusor).status();                   \
  }                                                        \
  lhs = std::move(statusor).value()

namespace persona {

// Returns `status` with `context` prepended to its message ("context: msg"),
// keeping the code. OK stays OK.
inline absl::Status Annotate(const absl::Status& status,
                             absl::string_view context) {
  if (status.ok()) return status;
  return absl::Status(status.code(),
                      absl::StrCat(context, ": ", status.message()));
}

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_STATUS_MACROS_H_
