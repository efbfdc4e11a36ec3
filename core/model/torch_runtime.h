// Process-wide libtorch runtime settings (threads, CPU capability), behind a
// torch-free header so server/ and tools/ need not include libtorch.
// Call ConfigureTorchRuntime() once from main() before the first model
// operation; the getters are thread-safe.
#ifndef PERSONA_CORE_MODEL_TORCH_RUNTIME_H_
#define PERSONA_CORE_MODEL_TORCH_RUNTIME_H_

#include <string>

#include "absl/status/status.h"

namespace persona::model {

struct TorchRuntimeInfo {
  std::string torch_version;
  int intra_op_threads = 0;
  int inter_op_threads = 0;
  std::string cpu_capability;  // e.g. "AVX512".
  bool cuda_available = false;
  int cuda_device_count = 0;
  // libgomp reads OMP_WAIT_POLICY once, when it loads, so it cannot be set
  // from main(). Without PASSIVE its idle threads spin and starve the BLAS
  // and gRPC threads: multi-threaded inference measured 2-3x slower here.
  bool omp_wait_policy_passive = false;
};

// Sets libtorch's intra-op thread count and the BLAS pool's (0 = one per
// hardware thread; blas_threads < 0 = the same as intra_op_threads).
absl::Status ConfigureTorchRuntime(int intra_op_threads, int blas_threads = -1);

TorchRuntimeInfo GetTorchRuntimeInfo();

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_TORCH_RUNTIME_H_
