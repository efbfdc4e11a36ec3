// Factories for the libtorch implementation of GestureModel. Torch-free
// header: callers (server, tools, tests) get a GestureModel without
// including libtorch.
#ifndef PERSONA_CORE_MODEL_TORCH_GESTURE_MODEL_H_
#define PERSONA_CORE_MODEL_TORCH_GESTURE_MODEL_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/model/gesture_model.h"
#include "core/model/model_config.h"

namespace persona::model {

struct ModelLoadOptions {
  std::string device = "cpu";      // "cpu" or "cuda:N".
  std::string precision = "fp32";  // "fp32" or "bf16" (transformers in bf16).
};

// Loads a model directory (config.json + model.safetensors).
absl::StatusOr<std::unique_ptr<GestureModel>> LoadGestureModel(const std::string& model_dir,
                                                                const ModelLoadOptions& options);

// Loads from in-memory files; `source` names them in errors.
absl::StatusOr<std::unique_ptr<GestureModel>> LoadGestureModelFromMemory(
    const std::string& config_json, const std::string& safetensors_bytes, const std::string& source,
    const ModelLoadOptions& options);

// A model with random weights (benchmarks, tests); deterministic in `seed`.
absl::StatusOr<std::unique_ptr<GestureModel>> CreateRandomGestureModel(const ModelConfig& config,
                                                                       uint64_t seed,
                                                                       const ModelLoadOptions& options);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_TORCH_GESTURE_MODEL_H_
