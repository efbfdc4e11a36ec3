// Writes a seed corpus for each fuzz target: small valid inputs of every
// format, so the fuzzers start from deep inside the parsers.
//   persona_fuzz_seeds <dir>   ->   <dir>/<fuzzer>/seed_<n>
#include <cstdio>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/data/textgrid.h"
#include "core/motion/motion_clip.h"
#include "core/util/file_io.h"
#include "core/util/npy.h"
#include "tests/testing/bvh_rig.h"

namespace {


bool WriteSeeds(const std::string& dir, const std::string& fuzzer, const std::vector<std::string>& seeds) {
  const std::string target = dir + "/" + fuzzer;
  std::filesystem::create_directories(target);
  for (size_t i = 0; i < seeds.size(); ++i) {
    if (!persona::WriteStringToFile(absl::StrCat(target, "/seed_", i), seeds[i]).ok()) return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <seed dir>\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  using persona::NpyArray;

  persona::motion::MotionClip clip = persona::motion::ZeroMotionClip(3);
  for (size_t i = 0; i < clip.poses.size(); ++i) clip.poses[i] = 0.01f * static_cast<float>(i % 50);
  for (size_t i = 0; i < clip.trans.size(); ++i) clip.trans[i] = 0.1 * static_cast<double>(i);
  clip.betas.resize(10);
  const std::string beat2 = *persona::motion::WriteBeat2NpzBytes(clip);
  persona::NpzContents small;
  small["a"] = NpyArray::FromFloats({2, 2}, std::vector<float>{1, 2, 3, 4});
  small["s"] = NpyArray::FromString("neutral");
  const std::string npy = persona::SerializeNpy(NpyArray::FromDoubles({3}, std::vector<double>{1, 2, 3}));
  bool ok = WriteSeeds(dir, "npz_fuzzer", {*persona::WriteNpzBytes(small), npy, *persona::WriteNpzBytes({})});
  ok = ok && WriteSeeds(dir, "beat2_npz_fuzzer", {beat2});
  persona::NpzContents talkshow;  // Two frames of every TalkSHOW array.
  for (const auto& [key, dims] : std::vector<std::pair<const char*, int>>{
           {"global_orient", 3}, {"body_pose_axis", 63}, {"jaw_pose", 3}, {"leye_pose", 3}, {"reye_pose", 3},
           {"left_hand_pose", 12}, {"right_hand_pose", 12}, {"expression", 100}, {"transl", 3}}) {
    talkshow[key] = NpyArray::FromFloats({2, dims}, std::vector<float>(2 * dims, 0.1f));
  }
  talkshow["betas"] = NpyArray::FromFloats({300}, std::vector<float>(300, 0.0f));
  talkshow["camera_transl"] = NpyArray::FromFloats({3}, std::vector<float>{0, 0, 5});
  ok = ok && WriteSeeds(dir, "talkshow_npz_fuzzer", {*persona::WriteNpzBytes(talkshow)});

  ok = ok && WriteSeeds(dir, "bvh_fuzzer",
                        {persona::testing::MinimalRigBvh(2, false), persona::testing::MinimalRigBvh(3, true),
                         "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation "
                                          "Zrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\n"
                                          "Frame Time: 0.04\n1 2 3\n"});

  persona::data::TextGrid grid;
  grid.xmax = 1.5;
  grid.tiers.push_back({"words", true, 0, 1.5, {{0, 0.5, ""}, {0.5, 1.5, "hello \"you\""}}});
  grid.tiers.push_back({"beats", false, 0, 1.5, {{0.7, 0.7, "b"}}});
  const std::string short_format =
      "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n0\n1\n<exists>\n1\n\"IntervalTier\"\n"
      "\"phones\"\n0\n1\n2\n0\n0.4\n\"sil\"\n0.4\n1\n\"AH0\"\n";
  ok = ok && WriteSeeds(dir, "textgrid_fuzzer", {persona::data::SerializeTextGrid(grid), short_format});
  ok = ok && WriteSeeds(dir, "sem_file_fuzzer",
                        {"01_beat_align\t0\t68.0\t68.0\t0.1\n",
                         "02_deictic_l\t0.5\t1.0\t0.5\t0.3\tthere\r\n03_iconic_m\t1\t2\t1\t0.6\tbig\n"});
  std::string s16("\x00\x02", 2);  // s16le mono, chunks of 3 bytes.
  std::string f32("\x03\x07", 2);  // f32le stereo, chunks of 8 bytes.
  for (int i = 0; i < 2000; ++i) {
    const int16_t v = static_cast<int16_t>((i * 37) % 20000 - 10000);
    s16.append(reinterpret_cast<const char*>(&v), 2);
    const float f = static_cast<float>(v) / 32768.0f;
    f32.append(reinterpret_cast<const char*>(&f), 4);
  }
  ok = ok && WriteSeeds(dir, "pcm_decoder_fuzzer", {s16, f32, std::string("\x01\x00\x00\x00\xc0\x7f", 6)});
  if (!ok) {
    std::fprintf(stderr, "persona_fuzz_seeds: cannot write seeds under %s\n", dir.c_str());
    return 1;
  }
  return 0;
}
