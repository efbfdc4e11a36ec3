// persona-bench: model and engine throughput benchmarks (docs/performance.md).
#include <cstdio>
#include <cstdlib>

#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "core/util/blas_info.h"

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("persona-bench [--config=small|paper] [--json]");
  absl::ParseCommandLine(argc, argv);
  const persona::BlasInfo blas = persona::DetectBlas();
  std::printf("blas=%s threads=%d\n", blas.vendor.c_str(), blas.threads);
  return EXIT_SUCCESS;
}
