// Checkpoints of a PersonaNet: its state dict as safetensors, plus the
// config.json and model card of a model directory (docs/checkpoint.md).
// Loading validates every tensor's name, dtype and shape and names the first
// tensor at fault; nothing is unpickled or executed.
//
// libtorch; include only from core/model and core/train. Thread-safe as
// long as no other thread uses the net.
#ifndef PERSONA_CORE_MODEL_CHECKPOINT_H_
#define PERSONA_CORE_MODEL_CHECKPOINT_H_

#include <torch/torch.h>

#include <string>

#include "absl/status/statusor.h"
#include "core/model/model_config.h"
#include "core/model/nn/persona_net.h"
#include "core/model/safetensors.h"

namespace persona::model {

// The net's parameters and buffers as float32 records, named by module path
// ("rvq.upper_encoder.net.0.weight"). Training-only tensors (EMA statistics)
// only when `include_training_state`.
SafetensorsFile ExportState(nn::PersonaNet& net, bool include_training_state);

// Copies `file`'s tensors into the net. Every tensor the net needs must be
// present with its exact shape (training-only ones too when
// `require_training_state`); unknown tensors are an error.
absl::Status ImportState(nn::PersonaNet& net, const SafetensorsFile& file, bool require_training_state,
                         const std::string& source);

// ImportState for the tensors named `module_prefix`... only ("rvq." for the
// RVQ-VAE): the same checks within that module; the rest of the net and of
// the file is left alone.
absl::Status ImportModuleState(nn::PersonaNet& net, const SafetensorsFile& file, const std::string& module_prefix,
                               bool require_training_state, const std::string& source);

// Model directory layout: config.json, model.safetensors (config also in its
// metadata), MODEL_CARD.md (optional, written by training).
constexpr char kConfigFileName[] = "config.json";
constexpr char kWeightsFileName[] = "model.safetensors";
constexpr char kModelCardFileName[] = "MODEL_CARD.md";

absl::Status SaveModelDirectory(nn::PersonaNet& net, const std::string& dir,
                                const std::string& model_card_markdown);

// Builds a net from config JSON and safetensors bytes (a directory's files or
// the embedded default model).
absl::StatusOr<nn::PersonaNet> LoadPersonaNet(const std::string& config_json,
                                              const std::string& safetensors_bytes,
                                              const std::string& source);
absl::StatusOr<nn::PersonaNet> LoadPersonaNetDirectory(const std::string& dir);

// A model directory's two files, read whole.
struct ModelFiles {
  std::string config_json;
  std::string safetensors_bytes;
  std::string weights_path;  // For error messages.
};
absl::StatusOr<ModelFiles> ReadModelDirectory(const std::string& dir);

// Replaces the Whisper encoder's weights by an operator's converted OpenAI
// Whisper-base file (names "encoder.conv1.weight", "encoder.blocks.0.attn.
// query.weight", ..., as in OpenAI's state dict; see docs/checkpoint.md).
absl::Status ImportWhisperWeights(nn::PersonaNet& net, const SafetensorsFile& whisper,
                                  const std::string& source);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_CHECKPOINT_H_
