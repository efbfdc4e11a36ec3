#include "core/train/train_checkpoint.h"

#include <cstdio>
#include <cstring>
#include <mutex>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/model/checkpoint.h"
#include "core/util/status_macros.h"

namespace persona::train {
namespace {

using model::SafetensorsFile;
using model::TensorDtype;
using model::TensorRecord;

constexpr char kModelPrefix[] = "model.";

TensorRecord ToRecord(const torch::Tensor& tensor) {
  auto host = tensor.detach().to(torch::kCPU).contiguous();
  TensorRecord record;
  switch (host.scalar_type()) {
    case torch::kFloat32:
      record.dtype = TensorDtype::kF32;
      break;
    case torch::kInt64:
      record.dtype = TensorDtype::kI64;
      break;
    case torch::kUInt8:
      record.dtype = TensorDtype::kU8;
      break;
    default:
      host = host.to(torch::kFloat32);
      record.dtype = TensorDtype::kF32;
  }
  record.shape = host.sizes().vec();
  record.data.assign(static_cast<const char*>(host.data_ptr()), host.numel() * host.element_size());
  return record;
}

// The key torch::optim uses for a parameter's state: its TensorImpl's
// address as text (`ostream << pointer`) in libtorch 1.x, the address
// itself in 2.x; `Key` is the state map's key type, so either compiles.
template <typename Key>
Key OptimizerKey(const torch::Tensor& parameter) {
  void* impl = parameter.unsafeGetTensorImpl();
  if constexpr (std::is_same_v<Key, std::string>) {
    std::ostringstream text;
    text << impl;
    return text.str();
  } else {
    return static_cast<Key>(impl);
  }
}

using OptimizerStateKey = std::decay_t<decltype(std::declval<torch::optim::Adam&>().state())>::key_type;

// A checkpoint's PersonaNet tensors under their module paths.
SafetensorsFile ModelTensorsOf(const SafetensorsFile& file) {
  SafetensorsFile state;
  for (const auto& [name, record] : file.tensors) {
    if (absl::StartsWith(name, kModelPrefix)) state.tensors[name.substr(std::strlen(kModelPrefix))] = record;
  }
  return state;
}

}  // namespace

absl::StatusOr<torch::Tensor> TensorFromRecord(const TensorRecord& record, torch::ScalarType expected,
                                               const std::string& name, const std::string& source) {
  torch::ScalarType type;
  switch (record.dtype) {
    case TensorDtype::kF32:
      type = torch::kFloat32;
      break;
    case TensorDtype::kI64:
      type = torch::kInt64;
      break;
    case TensorDtype::kU8:
      type = torch::kUInt8;
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat(source, ": '", name, "' has dtype ",
                                                     model::DtypeName(record.dtype)));
  }
  if (type != expected) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": '", name, "' has dtype ",
                                                   model::DtypeName(record.dtype), ", expected ",
                                                   c10::toString(expected)));
  }
  auto tensor = torch::empty(record.shape, torch::TensorOptions().dtype(type));
  // An empty tensor has no storage (null data_ptr), and memcpy must not be
  // passed null even for zero bytes.
  if (!record.data.empty()) std::memcpy(tensor.data_ptr(), record.data.data(), record.data.size());
  return tensor;
}

std::map<const void*, std::string> ParameterNames(torch::nn::Module& net) {
  std::map<const void*, std::string> names;
  for (const auto& item : net.named_parameters(/*recurse=*/true)) {
    names[item.value().unsafeGetTensorImpl()] = item.key();
  }
  return names;
}

void CheckpointWriter::AddModel(model::nn::PersonaNet& net) {
  SafetensorsFile state = model::ExportState(net, /*include_training_state=*/true);
  for (auto& [name, record] : state.tensors) file_.tensors[kModelPrefix + name] = std::move(record);
  file_.metadata["config"] = state.metadata["config"];
}

void CheckpointWriter::AddOptimizer(const std::string& name, torch::optim::Adam& optimizer,
                                    const std::map<const void*, std::string>& names) {
  auto& states = optimizer.state();
  for (auto& group : optimizer.param_groups()) {
    for (auto& parameter : group.params()) {
      auto it = states.find(OptimizerKey<OptimizerStateKey>(parameter));
      if (it == states.end()) continue;  // Never stepped (no gradient yet).
      const auto& state = static_cast<const torch::optim::AdamParamState&>(*it->second);
      const std::string prefix = absl::StrCat("optim.", name, ".", names.at(parameter.unsafeGetTensorImpl()));
      file_.tensors[prefix + ".exp_avg"] = ToRecord(state.exp_avg());
      file_.tensors[prefix + ".exp_avg_sq"] = ToRecord(state.exp_avg_sq());
      file_.tensors[prefix + ".step"] = ToRecord(torch::tensor({state.step()}, torch::kLong));
    }
  }
  file_.metadata["optimizer." + name] = "adam";
}

void CheckpointWriter::AddGenerator(const std::string& name, at::Generator& generator) {
  std::lock_guard<std::mutex> lock(generator.mutex());
  file_.tensors["rng." + name] = ToRecord(generator.get_state());
}

void CheckpointWriter::AddIndices(const std::string& name, const std::vector<int64_t>& values) {
  file_.tensors["data." + name] =
      ToRecord(torch::tensor(values, torch::kLong).view({static_cast<int64_t>(values.size())}));
}

absl::Status CheckpointWriter::Write(const std::string& path) const {
  const std::string temporary = path + ".partial";
  PERSONA_RETURN_IF_ERROR(model::WriteSafetensorsFile(temporary, file_));
  if (std::rename(temporary.c_str(), path.c_str()) != 0) {
    return absl::InternalError(absl::StrCat("cannot rename ", temporary, " to ", path));
  }
  return absl::OkStatus();
}

absl::StatusOr<CheckpointReader> CheckpointReader::Open(const std::string& path) {
  CheckpointReader reader;
  reader.path_ = path;
  PERSONA_ASSIGN_OR_RETURN(reader.file_, model::ReadSafetensorsFile(path));
  auto it = reader.file_.metadata.find("train_state");
  if (it == reader.file_.metadata.end()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a persona-train checkpoint (no train_state)"));
  }
  reader.state_json_ = it->second;
  return reader;
}

absl::Status CheckpointReader::RestoreModel(model::nn::PersonaNet& net) const {
  return model::ImportState(net, ModelTensorsOf(file_), /*require_training_state=*/true, path_);
}

absl::StatusOr<ModelFile> ReadModelFile(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(SafetensorsFile file, model::ReadSafetensorsFile(path));
  ModelFile model_file;
  auto state = file.metadata.find("train_state");
  if (state == file.metadata.end()) {
    model_file.tensors = std::move(file);  // An exported model: names are module paths already.
  } else {
    model_file.train_state_json = state->second;
    model_file.tensors = ModelTensorsOf(file);
  }
  return model_file;
}

bool CheckpointReader::HasOptimizer(const std::string& name) const {
  return file_.metadata.count("optimizer." + name) > 0;
}

absl::Status CheckpointReader::RestoreOptimizer(const std::string& name, torch::optim::Adam& optimizer,
                                                const std::map<const void*, std::string>& names) const {
  if (!HasOptimizer(name)) {
    return absl::InvalidArgumentError(absl::StrCat(path_, ": no state for optimizer '", name, "'"));
  }
  auto& states = optimizer.state();
  states.clear();
  for (auto& group : optimizer.param_groups()) {
    for (auto& parameter : group.params()) {
      const std::string prefix = absl::StrCat("optim.", name, ".", names.at(parameter.unsafeGetTensorImpl()));
      auto avg = file_.tensors.find(prefix + ".exp_avg");
      if (avg == file_.tensors.end()) continue;  // Had no state when saved.
      auto avg_sq = file_.tensors.find(prefix + ".exp_avg_sq");
      auto step = file_.tensors.find(prefix + ".step");
      if (avg_sq == file_.tensors.end() || step == file_.tensors.end()) {
        return absl::InvalidArgumentError(absl::StrCat(path_, ": incomplete optimizer state for '", prefix, "'"));
      }
      PERSONA_ASSIGN_OR_RETURN(torch::Tensor exp_avg, TensorFromRecord(avg->second, torch::kFloat32, avg->first, path_));
      PERSONA_ASSIGN_OR_RETURN(torch::Tensor exp_avg_sq,
                               TensorFromRecord(avg_sq->second, torch::kFloat32, avg_sq->first, path_));
      PERSONA_ASSIGN_OR_RETURN(torch::Tensor steps, TensorFromRecord(step->second, torch::kInt64, step->first, path_));
      if (exp_avg.sizes() != parameter.sizes() || exp_avg_sq.sizes() != parameter.sizes()) {
        return absl::InvalidArgumentError(absl::StrCat(path_, ": optimizer state '", prefix,
                                                       "' does not match the parameter's shape"));
      }
      auto state = std::make_unique<torch::optim::AdamParamState>();
      state->step(steps.item<int64_t>());
      state->exp_avg(exp_avg.to(parameter.device(), parameter.scalar_type()));
      state->exp_avg_sq(exp_avg_sq.to(parameter.device(), parameter.scalar_type()));
      states[OptimizerKey<OptimizerStateKey>(parameter)] = std::move(state);
    }
  }
  return absl::OkStatus();
}

absl::Status CheckpointReader::RestoreGenerator(const std::string& name, at::Generator& generator) const {
  auto it = file_.tensors.find("rng." + name);
  if (it == file_.tensors.end()) {
    return absl::InvalidArgumentError(absl::StrCat(path_, ": no state for random generator '", name, "'"));
  }
  PERSONA_ASSIGN_OR_RETURN(torch::Tensor state, TensorFromRecord(it->second, torch::kUInt8, it->first, path_));
  std::lock_guard<std::mutex> lock(generator.mutex());
  generator.set_state(state);
  return absl::OkStatus();
}

absl::StatusOr<std::vector<int64_t>> CheckpointReader::Indices(const std::string& name) const {
  auto it = file_.tensors.find("data." + name);
  if (it == file_.tensors.end()) {
    return absl::InvalidArgumentError(absl::StrCat(path_, ": no data entry '", name, "'"));
  }
  PERSONA_ASSIGN_OR_RETURN(torch::Tensor values, TensorFromRecord(it->second, torch::kInt64, it->first, path_));
  const int64_t* data = values.data_ptr<int64_t>();
  return std::vector<int64_t>(data, data + values.numel());
}

}  // namespace persona::train
