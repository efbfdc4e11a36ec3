// The persona-client subcommands. Each reads its flags, talks to the server
// and returns a process exit code (0 success, 1 failure, 2 usage). One
// command per process.
#ifndef PERSONA_CLIENT_COMMANDS_H_
#define PERSONA_CLIENT_COMMANDS_H_

#include <string>

namespace persona::client {

// Runs `command`: "stream", "generate", "info", "health" or "preview".
int RunCommand(const std::string& command);

int RunStream();
int RunGenerate();
int RunInfo();
int RunHealth();
// Needs no server: writes the browser preview of a motion file.
int RunPreview();

}  // namespace persona::client

#endif  // PERSONA_CLIENT_COMMANDS_H_
