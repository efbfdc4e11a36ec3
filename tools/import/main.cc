// persona-import: turns motion of other sources into BEAT2 npz files, the
// layout training data and style references use (docs/data.md).
//
//   persona-import --in=067_Speech_2_x_1_0.bvh --out=data/smplxflame_30/101_zeggs_0_1_1.npz
//   persona-import --in=talkshow/conan_0.npz --out=data/smplxflame_30/103_conan_0_1_1.npz
//
// Parts the source lacks (a video fit's hands, mocap's face) rest exactly in
// every frame, which is how training and the server know them as not
// captured (motion::CapturedParts). Prints the parts written.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_join.h"
#include "core/data/bvh.h"
#include "core/data/talkshow.h"
#include "core/motion/motion_clip.h"
#include "core/util/command_line.h"

ABSL_FLAG(std::string, in, "", "Source motion: a BVH file (.bvh) or a TalkSHOW/SHOW SMPL-X npz (.npz)");
ABSL_FLAG(std::string, out, "", "BEAT2 npz to write");
ABSL_FLAG(double, talkshow_height_m, 1.0, "TalkSHOW: the pelvis translation height of the first frame (metres)");

namespace {

absl::StatusOr<persona::data::ImportedMotion> Import(const std::string& path) {
  std::string extension = path.size() >= 4 ? absl::AsciiStrToLower(path.substr(path.size() - 4)) : "";
  if (extension == ".bvh") return persona::data::ReadBvh(path);
  if (extension == ".npz") return persona::data::ReadTalkShowNpz(path, absl::GetFlag(FLAGS_talkshow_height_m));
  return absl::InvalidArgumentError(path + ": expected a .bvh or a TalkSHOW .npz");
}

}  // namespace

int main(int argc, char** argv) {
  persona::ParseProjectCommandLine(argc, argv, "persona-import --in=FILE.bvh|FILE.npz --out=CLIP.npz");
  const std::string in = absl::GetFlag(FLAGS_in), out = absl::GetFlag(FLAGS_out);
  if (in.empty() || out.empty()) {
    std::fprintf(stderr, "persona-import: --in and --out are required\n");
    return 2;
  }
  absl::StatusOr<persona::data::ImportedMotion> imported = Import(in);
  if (!imported.ok()) {
    std::fprintf(stderr, "persona-import: %s\n", std::string(imported.status().message()).c_str());
    return EXIT_FAILURE;
  }
  if (absl::Status written = persona::motion::WriteBeat2Npz(out, imported->clip); !written.ok()) {
    std::fprintf(stderr, "persona-import: %s\n", std::string(written.message()).c_str());
    return EXIT_FAILURE;
  }
  std::vector<std::string> known, unknown;
  for (persona::motion::BodyPart part : persona::motion::kAllBodyParts) {
    (imported->Known(part) ? known : unknown).push_back(persona::motion::BodyPartName(part));
  }
  std::printf("%s: %d frames at 30 fps; captured: %s; not captured (rest): %s\n", out.c_str(),
              imported->clip.num_frames, absl::StrJoin(known, ", ").c_str(),
              unknown.empty() ? "none" : absl::StrJoin(unknown, ", ").c_str());
  return EXIT_SUCCESS;
}
