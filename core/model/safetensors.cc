#include "core/model/safetensors.h"

#include <cstring>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/file_io.h"

namespace persona::model {
namespace {

using nlohmann::json;

constexpr uint64_t kMaxHeaderBytes = 100 << 20;

absl::StatusOr<TensorDtype> ParseDtype(const std::string& name) {
  if (name == "F32") return TensorDtype::kF32;
  if (name == "F16") return TensorDtype::kF16;
  if (name == "BF16") return TensorDtype::kBF16;
  if (name == "I64") return TensorDtype::kI64;
  if (name == "I32") return TensorDtype::kI32;
  if (name == "U8") return TensorDtype::kU8;
  return absl::InvalidArgumentError(absl::StrCat("unsupported dtype '", name, "'"));
}

}  // namespace

const char* DtypeName(TensorDtype dtype) {
  switch (dtype) {
    case TensorDtype::kF32:
      return "F32";
    case TensorDtype::kF16:
      return "F16";
    case TensorDtype::kBF16:
      return "BF16";
    case TensorDtype::kI64:
      return "I64";
    case TensorDtype::kI32:
      return "I32";
    case TensorDtype::kU8:
      return "U8";
  }
  return "?";
}

int DtypeSize(TensorDtype dtype) {
  switch (dtype) {
    case TensorDtype::kF32:
    case TensorDtype::kI32:
      return 4;
    case TensorDtype::kF16:
    case TensorDtype::kBF16:
      return 2;
    case TensorDtype::kI64:
      return 8;
    case TensorDtype::kU8:
      return 1;
  }
  return 1;
}

int64_t TensorRecord::NumElements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

absl::StatusOr<SafetensorsFile> ParseSafetensors(absl::string_view bytes,
                                                 absl::string_view source) {
  auto error = [&](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", what));
  };
  if (bytes.size() < 8) return error("truncated: shorter than the 8-byte header length");
  uint64_t header_size = 0;
  std::memcpy(&header_size, bytes.data(), 8);  // Little-endian host (x86-64, aarch64).
  if (header_size > kMaxHeaderBytes || header_size > bytes.size() - 8) {
    return error(absl::StrCat("truncated or corrupt: header claims ", header_size,
                              " bytes, file has ", bytes.size()));
  }
  json header;
  try {
    header = json::parse(bytes.substr(8, header_size));
  } catch (const json::exception& e) {
    return error(absl::StrCat("header is not JSON: ", e.what()));
  }
  if (!header.is_object()) return error("header is not a JSON object");
  const absl::string_view data = bytes.substr(8 + header_size);

  SafetensorsFile file;
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == "__metadata__") {
      if (!it->is_object()) return error("__metadata__ is not an object");
      for (auto m = it->begin(); m != it->end(); ++m) {
        if (!m->is_string()) return error(absl::StrCat("metadata '", m.key(), "' is not a string"));
        file.metadata[m.key()] = m->get<std::string>();
      }
      continue;
    }
    const std::string& name = it.key();
    auto tensor_error = [&](absl::string_view what) {
      return error(absl::StrCat("tensor '", name, "': ", what));
    };
    TensorRecord record;
    std::vector<uint64_t> offsets;
    try {
      auto dtype = ParseDtype(it->at("dtype").get<std::string>());
      if (!dtype.ok()) return tensor_error(dtype.status().message());
      record.dtype = *dtype;
      record.shape = it->at("shape").get<std::vector<int64_t>>();
      offsets = it->at("data_offsets").get<std::vector<uint64_t>>();
    } catch (const json::exception& e) {
      return tensor_error(absl::StrCat("bad header entry: ", e.what()));
    }
    for (int64_t d : record.shape) {
      if (d < 0) return tensor_error("negative dimension");
    }
    if (offsets.size() != 2 || offsets[1] < offsets[0]) return tensor_error("bad data_offsets");
    if (offsets[1] > data.size()) {
      return tensor_error(absl::StrCat("data ends at byte ", offsets[1], " but the file has only ",
                                       data.size(), " data bytes (truncated?)"));
    }
    const uint64_t expected = static_cast<uint64_t>(record.NumElements()) * DtypeSize(record.dtype);
    if (offsets[1] - offsets[0] != expected) {
      return tensor_error(absl::StrCat("holds ", offsets[1] - offsets[0], " bytes, shape needs ",
                                       expected));
    }
    record.data.assign(data.data() + offsets[0], offsets[1] - offsets[0]);
    ranges.emplace_back(offsets[0], offsets[1]);
    file.tensors.emplace(name, std::move(record));
  }
  std::sort(ranges.begin(), ranges.end());
  uint64_t cursor = 0;
  for (const auto& [begin, end] : ranges) {
    if (begin != cursor) return error("tensor data ranges overlap or leave holes");
    cursor = end;
  }
  if (cursor != data.size()) {
    return error(absl::StrCat("trailing bytes after the last tensor (", data.size() - cursor, ")"));
  }
  return file;
}

absl::StatusOr<SafetensorsFile> ReadSafetensorsFile(const std::string& path) {
  auto bytes = ReadFileToString(path);
  if (!bytes.ok()) return bytes.status();
  return ParseSafetensors(*bytes, path);
}

std::string SerializeSafetensors(const SafetensorsFile& file) {
  json header = json::object();
  if (!file.metadata.empty()) header["__metadata__"] = file.metadata;
  uint64_t offset = 0;
  for (const auto& [name, record] : file.tensors) {
    header[name] = {{"dtype", DtypeName(record.dtype)},
                    {"shape", record.shape},
                    {"data_offsets", {offset, offset + record.data.size()}}};
    offset += record.data.size();
  }
  std::string header_text = header.dump();
  // Pad with spaces to 8-byte alignment so tensors can be mapped directly.
  header_text.append((8 - header_text.size() % 8) % 8, ' ');
  std::string out(8, '\0');
  const uint64_t header_size = header_text.size();
  std::memcpy(out.data(), &header_size, 8);
  out += header_text;
  out.reserve(out.size() + offset);
  for (const auto& [name, record] : file.tensors) out += record.data;
  return out;
}

absl::Status WriteSafetensorsFile(const std::string& path, const SafetensorsFile& file) {
  return WriteStringToFile(path, SerializeSafetensors(file));
}

}  // namespace persona::model
