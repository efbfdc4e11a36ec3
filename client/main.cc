// persona-client: command-line client of persona-server.
//
//   persona-client health --server=HOST:PORT
//
// Subcommands and their flags: README.md ("Run") and `persona-client --help`;
// the RPCs they call: docs/api.md.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/usage.h"
#include "client/commands.h"
#include "core/util/command_line.h"

int main(int argc, char** argv) {
  std::vector<char*> positional = persona::ParseProjectCommandLine(argc, argv,
      "persona-client <stream|generate|info|health|preview> [--server=HOST:PORT] [flags]");
  if (positional.size() != 2) {
    std::fprintf(stderr, "usage: %s\n", absl::ProgramUsageMessage().data());
    return 2;  // A usage error (commands.h).
  }
  return persona::client::RunCommand(positional[1]);
}
