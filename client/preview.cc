#include "client/preview.h"

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "client/preview_assets.h"
#include "core/motion/skeleton.h"
#include "core/motion/smplx_layout.h"
#include "core/train/plots.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace persona::client {
namespace {

constexpr int kSheetRowSeconds = 10;  // One row of the contact sheet.
constexpr int kSheetMaxRows = 6;

std::string HtmlEscaped(absl::string_view text) {
  return absl::StrReplaceAll(text, {{"&", "&amp;"}, {"<", "&lt;"}, {">", "&gt;"}, {"\"", "&quot;"}});
}

// The skeleton every 0.5 s, one row per 10 s, the root's path removed.
absl::Status WriteContactSheet(const std::string& png_path, const motion::MotionClip& clip,
                               const std::string& title) {
  motion::MotionClip in_place = clip;
  std::fill(in_place.trans.begin(), in_place.trans.end(), 0.0);
  const std::vector<float> positions = motion::SmplxSkeleton::Default().ForwardKinematics(in_place);
  const int frames_per_row = kSheetRowSeconds * clip.frame_rate_hz;
  const int step = std::max(1, clip.frame_rate_hz / 2);
  std::vector<train::SkeletonRow> rows;
  const size_t stride = 3 * motion::kNumJoints;
  for (int begin = 0; begin < clip.num_frames && static_cast<int>(rows.size()) < kSheetMaxRows;
       begin += frames_per_row) {
    const int end = std::min(clip.num_frames, begin + frames_per_row);
    train::SkeletonRow row;
    row.label = absl::StrCat(begin / clip.frame_rate_hz, " s");
    row.positions.assign(positions.begin() + begin * stride, positions.begin() + end * stride);
    // Every row shows the same columns; the last one holds its final pose.
    for (int t = end; t < begin + frames_per_row; ++t) {
      row.positions.insert(row.positions.end(), positions.begin() + (end - 1) * stride,
                           positions.begin() + end * stride);
    }
    rows.push_back(std::move(row));
  }
  std::vector<int> columns;
  for (int t = 0; t < std::min(frames_per_row, clip.num_frames); t += step) columns.push_back(t);
  return train::PlotSkeletonSheet(png_path, absl::StrCat(title, ": the skeleton every 0.5 s"), rows, columns);
}

}  // namespace

absl::Status CheckPreviewBuilt() {
  if (HasPreviewAssets()) return absl::OkStatus();
  return absl::FailedPreconditionError(
      "this persona-client was built without the browser preview: run scripts/install_web_deps.sh "
      "(three.js from npm) and rebuild");
}

std::string PreviewPage(absl::string_view title) {
  return absl::StrReplaceAll(PreviewPageTemplate(), {{"@TITLE@", HtmlEscaped(title)}});
}

std::string PreviewMotionScript(const std::vector<float>& joint_positions, double frame_rate_hz,
                                const std::string& audio_file, const std::string& live_url) {
  std::vector<int> parents(motion::kNumJoints);
  std::vector<std::string> names(motion::kNumJoints);
  for (int joint = 0; joint < motion::kNumJoints; ++joint) {
    parents[joint] = motion::JointParent(joint);
    names[joint] = motion::JointName(joint);
  }
  nlohmann::json motion = {{"fps", frame_rate_hz}, {"joints", motion::kNumJoints}, {"parents", parents},
                           {"names", names}};
  if (live_url.empty()) {
    std::string bytes(joint_positions.size() * sizeof(float), '\0');
    std::memcpy(bytes.data(), joint_positions.data(), bytes.size());  // Little-endian Float32Array.
    motion["positions"] = absl::Base64Escape(bytes);
    motion["frames"] = joint_positions.size() / (3 * motion::kNumJoints);
    if (!audio_file.empty()) motion["audio"] = audio_file;
  } else {
    motion["live"] = live_url;
  }
  return absl::StrCat("window.PERSONA_MOTION = ", motion.dump(), ";\n");
}

absl::Status WritePreviewFolder(const std::string& dir, const motion::MotionClip& clip,
                                const std::string& audio_path, const std::string& title) {
  PERSONA_RETURN_IF_ERROR(CheckPreviewBuilt());
  PERSONA_RETURN_IF_ERROR(clip.Validate("preview"));
  if (clip.num_frames == 0) return absl::InvalidArgumentError("preview: the motion has no frames");
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return absl::PermissionDeniedError(absl::StrCat(dir, ": cannot create: ", error.message()));
  std::string audio_file;
  if (!audio_path.empty()) {
    PERSONA_ASSIGN_OR_RETURN(std::string audio, ReadFileToString(audio_path));
    audio_file = absl::StrCat("audio", absl::AsciiStrToLower(std::filesystem::path(audio_path).extension().string()));
    PERSONA_RETURN_IF_ERROR(WriteStringToFile(dir + "/" + audio_file, audio));
  }
  const std::vector<float> positions = motion::SmplxSkeleton::Default().ForwardKinematics(clip);
  PERSONA_RETURN_IF_ERROR(WriteStringToFile(dir + "/index.html", PreviewPage(title)));
  PERSONA_RETURN_IF_ERROR(WriteStringToFile(dir + "/preview.js", PreviewScript()));
  PERSONA_RETURN_IF_ERROR(
      WriteStringToFile(dir + "/motion.js", PreviewMotionScript(positions, clip.frame_rate_hz, audio_file, "")));
  return WriteContactSheet(dir + "/contact_sheet.png", clip, title);
}

}  // namespace persona::client
