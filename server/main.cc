// persona-server: the PersonaGest gRPC service.
//
// Flags are documented in docs/operations.md; main() only parses them, sets
// up logging and signals, and hands over to ServerApp.
#include <cstdlib>
#include <string>

#include "absl/flags/flag.h"
#include "core/util/command_line.h"
#include "core/util/log.h"
#include "core/util/signals.h"
#include "server/server_app.h"
#include "server/server_flags.h"

ABSL_FLAG(std::string, log_level, "info", "debug, info, warning or error");

int main(int argc, char** argv) {
  persona::ParseProjectCommandLine(argc, argv,
      "persona-server --port=N --metrics_port=M [--model=DIR] "
      "[--device=cpu|cuda:N]");

  persona::LogLevel level;
  if (!persona::ParseLogLevel(absl::GetFlag(FLAGS_log_level), &level)) {
    PERSONA_LOG(Error) << "bad --log_level"
                       << persona::LogField("value", absl::GetFlag(FLAGS_log_level));
    return EXIT_FAILURE;
  }
  persona::SetMinLogLevel(level);
  if (auto status = persona::InstallTerminationHandlers(); !status.ok()) {
    PERSONA_LOG(Error) << "cannot install signal handlers" << persona::LogField("error", status.ToString());
    return EXIT_FAILURE;
  }

  auto options = persona::server::ServerOptionsFromFlags();
  if (!options.ok()) {
    PERSONA_LOG(Error) << "invalid flags"
                       << persona::LogField("error", options.status().ToString());
    return EXIT_FAILURE;
  }
  auto app = persona::server::ServerApp::Start(*options);
  if (!app.ok()) {
    PERSONA_LOG(Error) << "server failed to start"
                       << persona::LogField("error", app.status().ToString());
    return EXIT_FAILURE;
  }

  const int signal_number = persona::WaitForTerminationSignal();
  PERSONA_LOG(Info) << "termination signal received, draining"
                    << persona::LogField("signal", signal_number);
  (*app)->DrainAndStop();
  PERSONA_LOG(Info) << "server stopped";
  return EXIT_SUCCESS;
}
