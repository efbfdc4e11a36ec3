// Waiting for SIGTERM/SIGINT/SIGHUP from a normal thread.
//
// InstallTerminationHandlers() installs async-signal-safe handlers that only
// write the signal number to a pipe; WaitForTerminationSignal() reads it.
// A pipe rather than sigwait(), because libraries may start threads (with
// the signals unblocked) before main() runs. Thread-safe after installation.
#ifndef PERSONA_CORE_UTIL_SIGNALS_H_
#define PERSONA_CORE_UTIL_SIGNALS_H_

#include "absl/status/status.h"

namespace persona {

// Call once from main() before waiting.
absl::Status InstallTerminationHandlers();

// Blocks until a termination signal arrives; returns its number.
int WaitForTerminationSignal();

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_SIGNALS_H_
