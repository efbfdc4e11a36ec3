// persona-train: trains the PersonaGest model (see docs/training.md).
#include <cstdio>
#include <cstdlib>

#include "absl/flags/parse.h"
#include "absl/flags/usage.h"

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("persona-train --data=DIR --out=DIR [flags]");
  absl::ParseCommandLine(argc, argv);
  std::fprintf(stderr, "persona-train: training is not implemented yet\n");
  return EXIT_FAILURE;
}
