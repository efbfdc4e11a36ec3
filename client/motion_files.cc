#include "client/motion_files.h"

#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "core/data/bvh.h"
#include "core/motion/bvh_export.h"
#include "core/motion/gltf_export.h"
#include "core/util/file_io.h"

namespace persona::client {

absl::string_view MotionFileExtension(MotionFileFormat format) {
  switch (format) {
    case MotionFileFormat::kBeat2Npz:
      return ".npz";
    case MotionFileFormat::kBvh:
      return ".bvh";
    case MotionFileFormat::kGlb:
      return ".glb";
  }
  return "";
}

absl::StatusOr<MotionFileFormat> MotionFileFormatOfPath(const std::string& path) {
  const std::string extension = absl::AsciiStrToLower(std::filesystem::path(path).extension().string());
  if (extension.size() > 1) {
    if (absl::StatusOr<MotionFileFormat> format = ParseMotionFileFormat(extension.substr(1)); format.ok()) {
      return format;
    }
  }
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": the motion file must end in .npz (BEAT2), .bvh or .glb (glTF binary)"));
}

absl::StatusOr<MotionFileFormat> ParseMotionFileFormat(absl::string_view name) {
  if (name == "npz") return MotionFileFormat::kBeat2Npz;
  if (name == "bvh") return MotionFileFormat::kBvh;
  if (name == "glb") return MotionFileFormat::kGlb;
  return absl::InvalidArgumentError(absl::StrCat("unknown motion format '", name, "' (npz, bvh or glb)"));
}

absl::Status WriteMotionFile(const std::string& path, const motion::MotionClip& clip, MotionFileFormat format) {
  switch (format) {
    case MotionFileFormat::kBeat2Npz:
      return motion::WriteBeat2Npz(path, clip);
    case MotionFileFormat::kBvh:
      return motion::WriteBvh(path, clip);
    case MotionFileFormat::kGlb:
      return motion::WriteGlb(path, clip);
  }
  return absl::InternalError("unknown motion format");
}

absl::Status CheckMotionFile(const std::string& path, MotionFileFormat format) {
  if (format == MotionFileFormat::kBeat2Npz) return motion::ReadBeat2Npz(path).status();
  absl::StatusOr<std::string> bytes = ReadFileToString(path);
  if (!bytes.ok()) return bytes.status();
  if (format == MotionFileFormat::kBvh) return data::ParseBvh(*bytes, path).status();
  return motion::CheckGlbContainer(*bytes, path);
}

}  // namespace persona::client
