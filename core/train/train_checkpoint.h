// Training checkpoints for exact resume, as safetensors (nothing pickled):
//   model.<name>                   every PersonaNet tensor, EMA codebook
//                                  statistics included (F32)
//   optim.<opt>.<param>.exp_avg    Adam first and second moments (F32) and
//   optim.<opt>.<param>.exp_avg_sq step count (I64) of every parameter that
//   optim.<opt>.<param>.step       has optimizer state
//   rng.<name>                     generator states (U8, get_state())
//   data.<name>                    I64 arrays (the epoch's window order)
// and the trainer's counters as JSON in the metadata entry "train_state".
//
// libtorch; include only from core/train. Not thread-safe: the caller owns
// the net and optimizers.
#ifndef PERSONA_CORE_TRAIN_TRAIN_CHECKPOINT_H_
#define PERSONA_CORE_TRAIN_TRAIN_CHECKPOINT_H_

#include <torch/torch.h>

#include <map>
#include <string>

#include "absl/status/statusor.h"
#include "core/model/nn/persona_net.h"
#include "core/model/safetensors.h"

namespace persona::train {

// Builds a checkpoint file piece by piece.
class CheckpointWriter {
 public:
  void AddModel(model::nn::PersonaNet& net);
  // Adam state of `optimizer`'s parameters, named by `names` (module paths).
  void AddOptimizer(const std::string& name, torch::optim::Adam& optimizer,
                    const std::map<const void*, std::string>& names);
  void AddGenerator(const std::string& name, at::Generator& generator);
  void AddIndices(const std::string& name, const std::vector<int64_t>& values);
  void SetState(const std::string& json) { file_.metadata["train_state"] = json; }

  // Writes atomically (a temporary file, then rename).
  absl::Status Write(const std::string& path) const;

 private:
  model::SafetensorsFile file_;
};

// Reads one back; each Restore* reports a missing or malformed entry.
class CheckpointReader {
 public:
  static absl::StatusOr<CheckpointReader> Open(const std::string& path);

  const std::string& state_json() const { return state_json_; }
  absl::Status RestoreModel(model::nn::PersonaNet& net) const;
  absl::Status RestoreOptimizer(const std::string& name, torch::optim::Adam& optimizer,
                                const std::map<const void*, std::string>& names) const;
  absl::Status RestoreGenerator(const std::string& name, at::Generator& generator) const;
  absl::StatusOr<std::vector<int64_t>> Indices(const std::string& name) const;
  bool HasOptimizer(const std::string& name) const;

 private:
  std::string path_;
  model::SafetensorsFile file_;
  std::string state_json_;
};

// The PersonaNet tensors of a training checkpoint or of an exported
// model.safetensors, named by module path, and the checkpoint's train_state
// JSON (empty for an exported model).
struct ModelFile {
  model::SafetensorsFile tensors;
  std::string train_state_json;
};
absl::StatusOr<ModelFile> ReadModelFile(const std::string& path);

// `record` as a CPU tensor of dtype `expected`; INVALID_ARGUMENT naming
// `name` and `source` for another dtype.
absl::StatusOr<torch::Tensor> TensorFromRecord(const model::TensorRecord& record, torch::ScalarType expected,
                                               const std::string& name, const std::string& source);

// Module-path names of `net`'s parameters, keyed by their TensorImpl, for
// naming optimizer state.
std::map<const void*, std::string> ParameterNames(torch::nn::Module& net);

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_TRAIN_CHECKPOINT_H_
