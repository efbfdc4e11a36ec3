// persona-import on the real ZEGGS BVH and a TalkSHOW clip: BEAT2 npz files
// that load as training clips with the source's missing parts known missing.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <filesystem>
#include <string>

#include "absl/time/time.h"
#include "core/data/beat2_dataset.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"
#include "tests/testing/subprocess.h"

namespace persona {
namespace {

namespace fs = std::filesystem;
using ::persona::testing::IsOk;
using ::testing::HasSubstr;

testing::CommandResult Import(const std::string& in, const std::string& out) {
  return testing::RunCommand({testing::BinaryDir() + "/persona-import", "--in=" + in, "--out=" + out},
                             absl::Minutes(1));
}

TEST(ImportToolTest, BvhAndTalkShowBecomeTrainingClipsThatKnowTheirMissingParts) {
  const std::optional<std::string> beat2 = testing::Beat2FixtureDir();
  if (!beat2) GTEST_SKIP() << "no fixtures (../shared/fixtures)";
  const fs::path fixtures = fs::path(*beat2).parent_path();
  const fs::path bvh = fixtures / "zeggs" / "067_Speech_2_x_1_0";
  const fs::path talkshow = fixtures / "talkshow" / "chemistry_68991-00_00_23-00_00_33";
  if (!fs::exists(bvh.string() + ".bvh") || !fs::exists(talkshow.string() + ".npz")) {
    GTEST_SKIP() << "no ZEGGS or TalkSHOW fixture";
  }
  const std::string dir = testing::MakeTempDir("import");
  struct Case {
    fs::path source;
    std::string extension;
    std::string id;
    std::string printed;
    std::array<bool, 4> known;  // upper, hands, lower, face
  };
  const Case cases[] = {
      {bvh, ".bvh", "101_zeggs_0_1_1", "captured: upper, hands, lower; not captured (rest): face",
       {true, true, true, false}},
      {talkshow, ".npz", "102_chemistry_0_1_1", "captured: upper, lower, face; not captured (rest): hands",
       {true, false, true, true}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.id);
    const std::string out = dir + "/" + c.id + ".npz";
    testing::CommandResult result = Import(c.source.string() + c.extension, out);
    ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
    EXPECT_THAT(result.stdout_text, HasSubstr(c.printed));
    data::Beat2Dataset::ClipFiles files;
    files.motion_npz = out;
    files.audio = c.source.string() + ".wav";
    absl::StatusOr<data::Beat2Dataset> dataset = data::Beat2Dataset::OpenClip(files, {});
    ASSERT_THAT(dataset, IsOk());
    ASSERT_EQ(dataset->clips().size(), 1u);
    const data::Beat2Clip& clip = dataset->clips()[0];
    EXPECT_EQ(clip.speaker_id, std::stoi(c.id));
    EXPECT_EQ(clip.part_known, c.known);
    EXPECT_GT(clip.num_frames, 250);
  }
  testing::CommandResult bad = Import(dir + "/notes.txt", dir + "/x.npz");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_THAT(bad.stderr_text, HasSubstr("notes.txt: expected a .bvh or a TalkSHOW .npz"));
}

}  // namespace
}  // namespace persona
