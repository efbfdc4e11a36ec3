// persona-client preview: a folder with a page that plays a motion file as a
// 3-D skeleton with its audio (client/preview.h).
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "absl/flags/declare.h"
#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "client/commands.h"
#include "client/preview.h"
#include "core/data/bvh.h"
#include "core/motion/motion_clip.h"

ABSL_DECLARE_FLAG(std::string, audio);
ABSL_DECLARE_FLAG(std::string, out);
ABSL_FLAG(std::string, motion, "", "preview: the motion to play, a BEAT2 .npz or a .bvh");

namespace persona::client {

int RunPreview() {
  const std::string motion_path = absl::GetFlag(FLAGS_motion), out_dir = absl::GetFlag(FLAGS_out);
  if (motion_path.empty() || out_dir.empty()) {
    std::fprintf(stderr, "preview needs --motion=FILE.npz|.bvh and --out=DIR (and --audio=FILE to hear it)\n");
    return 2;
  }
  if (absl::Status built = CheckPreviewBuilt(); !built.ok()) {
    std::fprintf(stderr, "%s\n", std::string(built.message()).c_str());
    return EXIT_FAILURE;
  }
  const std::string extension = absl::AsciiStrToLower(std::filesystem::path(motion_path).extension().string());
  absl::StatusOr<motion::MotionClip> clip;
  if (extension == ".npz") {
    clip = motion::ReadBeat2Npz(motion_path);
  } else if (extension == ".bvh") {
    absl::StatusOr<data::ImportedMotion> imported = data::ReadBvh(motion_path);
    clip = imported.ok() ? absl::StatusOr<motion::MotionClip>(imported->clip) : imported.status();
  } else {
    std::fprintf(stderr, "--motion: %s must be a BEAT2 .npz or a .bvh\n", motion_path.c_str());
    return 2;
  }
  if (!clip.ok()) {
    std::fprintf(stderr, "%s\n", clip.status().ToString().c_str());
    return EXIT_FAILURE;
  }
  const std::string title = std::filesystem::path(motion_path).filename().string();
  if (absl::Status written = WritePreviewFolder(out_dir, *clip, absl::GetFlag(FLAGS_audio), title); !written.ok()) {
    std::fprintf(stderr, "%s\n", written.ToString().c_str());
    return EXIT_FAILURE;
  }
  std::fprintf(stderr,
               "preview of %d frames written; open %s/index.html in a browser (contact sheet: %s/contact_sheet.png)\n",
               clip->num_frames, out_dir.c_str(), out_dir.c_str());
  return EXIT_SUCCESS;
}

}  // namespace persona::client
