// Reading and writing the safetensors format (https://huggingface.co/docs/
// safetensors): an 8-byte little-endian header length, a JSON header mapping
// tensor names to {dtype, shape, data_offsets}, then the raw tensor bytes.
// Chosen over pickle-based formats because loading it executes nothing.
//
// Torch-free value types; every function is thread-safe.
#ifndef PERSONA_CORE_MODEL_SAFETENSORS_H_
#define PERSONA_CORE_MODEL_SAFETENSORS_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace persona::model {

enum class TensorDtype { kF32, kF16, kBF16, kI64, kI32, kU8 };

const char* DtypeName(TensorDtype dtype);  // Safetensors spelling, e.g. "F32".
int DtypeSize(TensorDtype dtype);

struct TensorRecord {
  TensorDtype dtype = TensorDtype::kF32;
  std::vector<int64_t> shape;
  std::string data;  // Little-endian, C order; size = numel * DtypeSize.

  int64_t NumElements() const;
};

struct SafetensorsFile {
  std::map<std::string, std::string> metadata;  // The "__metadata__" entry.
  std::map<std::string, TensorRecord> tensors;
};

// Parses and validates the whole file: header bounds, dtypes, that each
// tensor's byte range matches its shape and lies inside the file, and that the
// ranges tile the data section. Errors name `source` and the tensor.
absl::StatusOr<SafetensorsFile> ParseSafetensors(absl::string_view bytes,
                                                 absl::string_view source);
absl::StatusOr<SafetensorsFile> ReadSafetensorsFile(const std::string& path);

std::string SerializeSafetensors(const SafetensorsFile& file);
absl::Status WriteSafetensorsFile(const std::string& path, const SafetensorsFile& file);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_SAFETENSORS_H_
