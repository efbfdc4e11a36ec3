// Command-line flags of persona-server (documented in docs/operations.md).
#ifndef PERSONA_SERVER_SERVER_FLAGS_H_
#define PERSONA_SERVER_SERVER_FLAGS_H_

#include "absl/status/statusor.h"
#include "server/server_options.h"

namespace persona::server {

// Builds ServerOptions from the parsed flags; rejects inconsistent values
// with a message naming the flag.
absl::StatusOr<ServerOptions> ServerOptionsFromFlags();

// The same checks for options built in code (tests).
absl::StatusOr<ServerOptions> ValidateServerOptions(const ServerOptions& options);

}  // namespace persona::server

#endif  // PERSONA_SERVER_SERVER_FLAGS_H_
