// The persona-client subcommands. Each reads its flags, talks to the server
// and returns a process exit code. Not thread-safe (one command per process).
#ifndef PERSONA_CLIENT_COMMANDS_H_
#define PERSONA_CLIENT_COMMANDS_H_

#include <string>

namespace persona::client {

// Runs `command` ("stream", "generate", "info" or "health").
int RunCommand(const std::string& command);

}  // namespace persona::client

#endif  // PERSONA_CLIENT_COMMANDS_H_
