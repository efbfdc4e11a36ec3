// Parsing of the device names operators pass ("cpu", "cuda", "cuda:N"),
// shared by model loading and training so both accept and reject the same
// names. libtorch header: include only from core/model and core/train.
// Thread-safe.
#ifndef PERSONA_CORE_MODEL_TORCH_DEVICE_H_
#define PERSONA_CORE_MODEL_TORCH_DEVICE_H_

#include <c10/core/Device.h>

#include <string>

#include "absl/status/statusor.h"

namespace persona::model {

// INVALID_ARGUMENT for a malformed name or a CUDA index out of range;
// FAILED_PRECONDITION for CUDA on a libtorch build without it.
absl::StatusOr<c10::Device> ParseTorchDevice(const std::string& text);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_TORCH_DEVICE_H_
