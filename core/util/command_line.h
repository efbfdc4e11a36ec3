// Command-line set-up shared by every executable of the project.
#ifndef PERSONA_CORE_UTIL_COMMAND_LINE_H_
#define PERSONA_CORE_UTIL_COMMAND_LINE_H_

#include <vector>

#include "absl/strings/string_view.h"

namespace persona {

// Sets the usage line, makes `--help` list the project's own flags (Abseil
// lists only flags defined in a file named like the binary by default, and
// ours live in main.cc and shared flag files), and parses the command line.
// Returns the positional arguments, argv[0] first. Call once, first thing
// in main(); not thread-safe.
std::vector<char*> ParseProjectCommandLine(int argc, char** argv,
                                           absl::string_view usage);

// Whether `--help` lists a flag defined in `file`: everything but Abseil's
// own flags. Exposed for its test.
bool IsProjectFlagFile(absl::string_view file);

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_COMMAND_LINE_H_
