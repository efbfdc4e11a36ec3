#include "core/model/checkpoint.h"

#include <cstring>
#include <filesystem>
#include <set>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

namespace persona::model {
namespace {

std::map<std::string, torch::Tensor> NamedTensors(nn::PersonaNet& net) {
  std::map<std::string, torch::Tensor> named;
  for (const auto& item : net->named_parameters(/*recurse=*/true)) named[item.key()] = item.value();
  for (const auto& item : net->named_buffers(/*recurse=*/true)) named[item.key()] = item.value();
  return named;
}

std::string ShapeText(at::IntArrayRef shape) { return absl::StrCat("(", absl::StrJoin(shape, ", "), ")"); }

absl::Status CopyRecordInto(const TensorRecord& record, torch::Tensor& target, const std::string& name,
                            const std::string& source) {
  if (record.dtype != TensorDtype::kF32) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": tensor '", name, "' has dtype ",
                                                   DtypeName(record.dtype), ", expected F32"));
  }
  if (at::IntArrayRef(record.shape) != target.sizes()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": tensor '", name, "' has shape ",
                                                   ShapeText(record.shape), ", expected ",
                                                   ShapeText(target.sizes())));
  }
  auto host = torch::from_blob(const_cast<char*>(record.data.data()), target.sizes(), torch::kFloat32);
  if (!torch::isfinite(host).all().item<bool>()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": tensor '", name, "' holds NaN or Inf values"));
  }
  torch::NoGradGuard no_grad;
  target.copy_(host.to(target.device(), target.dtype()));
  return absl::OkStatus();
}

}  // namespace

SafetensorsFile ExportState(nn::PersonaNet& net, bool include_training_state) {
  SafetensorsFile file;
  file.metadata["format"] = "persona-gest";
  file.metadata["config"] = ConfigToJson(net->config());
  for (auto& [name, tensor] : NamedTensors(net)) {
    if (!include_training_state && nn::IsTrainingOnlyTensor(name)) continue;
    auto host = tensor.detach().to(torch::kCPU, torch::kFloat32).contiguous();
    TensorRecord record;
    record.dtype = TensorDtype::kF32;
    record.shape = host.sizes().vec();
    record.data.assign(static_cast<const char*>(host.data_ptr()), host.numel() * sizeof(float));
    file.tensors.emplace(name, std::move(record));
  }
  return file;
}

absl::Status ImportState(nn::PersonaNet& net, const SafetensorsFile& file, bool require_training_state,
                         const std::string& source) {
  return ImportModuleState(net, file, "", require_training_state, source);
}

absl::Status ImportModuleState(nn::PersonaNet& net, const SafetensorsFile& file, const std::string& module_prefix,
                               bool require_training_state, const std::string& source) {
  auto named = NamedTensors(net);
  for (const auto& [name, record] : file.tensors) {
    if (!absl::StartsWith(name, module_prefix)) continue;
    if (named.find(name) == named.end()) {
      return absl::InvalidArgumentError(absl::StrCat(
          source, ": unexpected tensor '", name, "' (not part of a ", net->config().preset, " model)"));
    }
  }
  for (auto& [name, tensor] : named) {
    if (!absl::StartsWith(name, module_prefix)) continue;
    auto it = file.tensors.find(name);
    if (it == file.tensors.end()) {
      if (nn::IsTrainingOnlyTensor(name) && !require_training_state) continue;
      if (nn::IsOptionalTensor(name)) continue;
      return absl::InvalidArgumentError(absl::StrCat(source, ": missing tensor '", name, "' ",
                                                     ShapeText(tensor.sizes())));
    }
    PERSONA_RETURN_IF_ERROR(CopyRecordInto(it->second, tensor, name, source));
  }
  return absl::OkStatus();
}

absl::Status SaveModelDirectory(nn::PersonaNet& net, const std::string& dir,
                                const std::string& model_card_markdown) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return absl::PermissionDeniedError(absl::StrCat(dir, ": ", error.message()));
  const std::filesystem::path root(dir);
  PERSONA_RETURN_IF_ERROR(
      WriteStringToFile((root / kConfigFileName).string(), ConfigToJson(net->config())));
  PERSONA_RETURN_IF_ERROR(
      WriteSafetensorsFile((root / kWeightsFileName).string(), ExportState(net, false)));
  if (!model_card_markdown.empty()) {
    PERSONA_RETURN_IF_ERROR(
        WriteStringToFile((root / kModelCardFileName).string(), model_card_markdown));
  }
  return absl::OkStatus();
}

absl::StatusOr<nn::PersonaNet> LoadPersonaNet(const std::string& config_json,
                                              const std::string& safetensors_bytes,
                                              const std::string& source) {
  PERSONA_ASSIGN_OR_RETURN(ModelConfig config, ConfigFromJson(config_json));
  PERSONA_ASSIGN_OR_RETURN(SafetensorsFile file, ParseSafetensors(safetensors_bytes, source));
  try {
    nn::PersonaNet net(config);
    PERSONA_RETURN_IF_ERROR(ImportState(net, file, /*require_training_state=*/false, source));
    if (file.tensors.find("speaker_rest_pose") == file.tensors.end()) {
      // Written before rest poses: every speaker rests at the mean pose.
      torch::NoGradGuard no_grad;
      net->speaker_rest_pose.copy_(net->normalizer_mean.unsqueeze(0).expand_as(net->speaker_rest_pose));
    }
    net->eval();
    return net;
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(source, ": cannot build the model: ", e.what()));
  }
}

absl::StatusOr<ModelFiles> ReadModelDirectory(const std::string& dir) {
  const std::filesystem::path root(dir);
  ModelFiles files;
  PERSONA_ASSIGN_OR_RETURN(files.config_json, ReadFileToString((root / kConfigFileName).string()));
  files.weights_path = (root / kWeightsFileName).string();
  PERSONA_ASSIGN_OR_RETURN(files.safetensors_bytes, ReadFileToString(files.weights_path));
  return files;
}

absl::StatusOr<nn::PersonaNet> LoadPersonaNetDirectory(const std::string& dir) {
  PERSONA_ASSIGN_OR_RETURN(ModelFiles files, ReadModelDirectory(dir));
  return LoadPersonaNet(files.config_json, files.safetensors_bytes, files.weights_path);
}

absl::Status ImportWhisperWeights(nn::PersonaNet& net, const SafetensorsFile& whisper,
                                  const std::string& source) {
  if (net->config().speech.kind != "whisper_base") {
    return absl::FailedPreconditionError("the model's speech encoder is not whisper_base");
  }
  // OpenAI names -> module paths: "encoder.blocks.0.attn.query.weight" ->
  // "rvq.speech_whisper.encoder.blocks.0.attn_query.weight".
  auto named = NamedTensors(net);
  int imported = 0;
  for (const auto& [name, record] : whisper.tensors) {
    if (name.rfind("encoder.", 0) != 0) continue;  // The decoder is not used.
    const std::string path = absl::StrCat(
        "rvq.speech_whisper.", absl::StrReplaceAll(name, {{".attn.", ".attn_"}, {".mlp.", ".mlp_"}}));
    auto it = named.find(path);
    if (it == named.end()) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": unexpected Whisper tensor '", name, "'"));
    }
    PERSONA_RETURN_IF_ERROR(CopyRecordInto(record, it->second, name, source));
    ++imported;
  }
  int expected = 0;
  for (const auto& [name, tensor] : named) {
    if (name.rfind("rvq.speech_whisper.encoder.", 0) == 0) ++expected;
  }
  if (imported != expected) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": holds ", imported, " of the ", expected,
                                                   " Whisper-base encoder tensors"));
  }
  return absl::OkStatus();
}

}  // namespace persona::model
