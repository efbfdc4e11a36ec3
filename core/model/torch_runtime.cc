#include "core/model/torch_runtime.h"

#include <malloc.h>

#include <cstdlib>
#include <thread>

#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <torch/version.h>
#include <ATen/Version.h>
#include <torch/cuda.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/util/blas_info.h"

namespace persona::model {

absl::Status ConfigureTorchRuntime(int intra_op_threads, int blas_threads) {
  if (intra_op_threads < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("threads must be >= 0, got ", intra_op_threads));
  }
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  const int threads = intra_op_threads == 0 ? cores : intra_op_threads;
  const int blas = blas_threads < 0 ? threads : (blas_threads == 0 ? cores : blas_threads);
  // Inference allocates and frees the same multi-megabyte tensors every
  // decoding step. Above glibc's default 128 KiB mmap threshold each one is a
  // fresh mmap whose pages fault in zeroed; keeping them in the heap instead
  // removes that churn (measured in docs/performance.md).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  try {
    at::set_num_threads(threads > 0 ? threads : 1);
    // Denormal floats (e.g. softmax tails) cost ~100x per operation on x86;
    // inference never needs them.
    at::globalContext().setFlushDenormal(true);
    // libtorch hands matrix products to the BLAS, whose own pool must match.
    SetBlasThreads(blas > 0 ? blas : 1);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("cannot set torch threads: ", e.what()));
  }
  return absl::OkStatus();
}

TorchRuntimeInfo GetTorchRuntimeInfo() {
  TorchRuntimeInfo info;
  info.torch_version = absl::StrCat(TORCH_VERSION_MAJOR, ".", TORCH_VERSION_MINOR, ".", TORCH_VERSION_PATCH);
  info.intra_op_threads = at::get_num_threads();
  info.inter_op_threads = at::get_num_interop_threads();
  // get_cpu_capability() is not exported by Debian's build; show_config()
  // carries the same fact as "CPU capability usage: AVX512".
  const std::string config = at::show_config();
  const std::string key = "CPU capability usage: ";
  if (const size_t at_key = config.find(key); at_key != std::string::npos) {
    const size_t begin = at_key + key.size();
    info.cpu_capability = config.substr(begin, config.find('\n', begin) - begin);
  }
  const char* wait_policy = std::getenv("OMP_WAIT_POLICY");
  info.omp_wait_policy_passive = wait_policy != nullptr && absl::EqualsIgnoreCase(wait_policy, "passive");
  info.cuda_available = torch::cuda::is_available();
  info.cuda_device_count = static_cast<int>(torch::cuda::device_count());
  return info;
}

}  // namespace persona::model
