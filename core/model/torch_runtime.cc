#include "core/model/torch_runtime.h"

#include <thread>

#include <ATen/Parallel.h>
#include <torch/version.h>
#include <ATen/Version.h>
#include <torch/cuda.h>

#include "absl/strings/str_cat.h"

namespace persona::model {

absl::Status ConfigureTorchRuntime(int intra_op_threads) {
  if (intra_op_threads < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("threads must be >= 0, got ", intra_op_threads));
  }
  const int threads = intra_op_threads == 0
                          ? static_cast<int>(std::thread::hardware_concurrency())
                          : intra_op_threads;
  try {
    at::set_num_threads(threads > 0 ? threads : 1);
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
  info.cuda_available = torch::cuda::is_available();
  info.cuda_device_count = static_cast<int>(torch::cuda::device_count());
  return info;
}

}  // namespace persona::model
