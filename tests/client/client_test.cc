// persona-client end to end: each command run as its own process against a
// persona-server process on a small random-weight model, as an operator or a
// batch script would run them.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/audio/audio_file.h"
#include "core/data/bvh.h"
#include "core/motion/gltf_export.h"
#include "core/motion/motion_clip.h"
#include "core/motion/skeleton.h"
#include "core/util/file_io.h"
#include "nlohmann/json.hpp"
#include "tests/testing/bvh_rig.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/random_model.h"
#include "tests/testing/subprocess.h"

namespace persona {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A speech-like tone: a 190 Hz carrier with a 3 Hz syllable envelope.
audio::AudioBuffer Speechlike(double seconds, int sample_rate_hz, int num_channels) {
  audio::AudioBuffer audio{sample_rate_hz, num_channels, {}};
  const int64_t frames = std::llround(seconds * sample_rate_hz);
  for (int64_t i = 0; i < frames; ++i) {
    const double t = static_cast<double>(i) / sample_rate_hz;
    const float value = static_cast<float>(0.25 * (0.5 + 0.5 * std::sin(2 * M_PI * 3 * t)) * std::sin(2 * M_PI * 190 * t));
    for (int c = 0; c < num_channels; ++c) audio.samples.push_back(value);
  }
  return audio;
}

class ClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    const std::string model_dir = dir_ + "/model";
    ASSERT_TRUE(testing::WriteRandomModelDirectory(testing::SmallTestConfig(), 5, model_dir).ok());
    server_ = std::make_unique<testing::Subprocess>(std::vector<std::string>{
        testing::BinaryDir() + "/persona-server", "--port=0", "--metrics_port=-1", "--listen_address=127.0.0.1",
        "--model=" + model_dir});
    auto listening = server_->WaitForStderr("grpc_port=", absl::Seconds(120));
    ASSERT_TRUE(listening.has_value()) << "persona-server did not start";
    const size_t at = listening->find("grpc_port=") + 10;
    int port = 0;
    ASSERT_TRUE(absl::SimpleAtoi(listening->substr(at, listening->find(' ', at) - at), &port)) << *listening;
    server_flag_ = absl::StrCat("--server=127.0.0.1:", port);
  }

  // Runs persona-client with `args` (the server flag added).
  testing::CommandResult Client(std::vector<std::string> args) {
    args.insert(args.begin(), testing::BinaryDir() + "/persona-client");
    args.insert(args.begin() + 2, server_flag_);
    return testing::RunCommand(args, absl::Seconds(300));
  }

  std::string WriteAudio(const std::string& name, double seconds, int sample_rate_hz, int num_channels,
                         audio::AudioFileFormat format = audio::AudioFileFormat::kWavPcm16) {
    const std::string path = dir_ + "/" + name;
    EXPECT_TRUE(audio::WriteAudioFile(path, Speechlike(seconds, sample_rate_hz, num_channels), format).ok());
    return path;
  }

  // The JSON object the command printed as its last stdout line.
  static nlohmann::json LastJsonLine(const std::string& stdout_text) {
    std::vector<std::string> lines = absl::StrSplit(stdout_text, '\n', absl::SkipEmpty());
    if (lines.empty()) return nlohmann::json();
    return nlohmann::json::parse(lines.back(), nullptr, /*allow_exceptions=*/false);
  }

  std::string dir_;
  std::string server_flag_;
  std::unique_ptr<testing::Subprocess> server_;
};

TEST_F(ClientTest, StreamWritesOneFramePerThirtiethOfASecondAsNpzJsonAndJsonLines) {
  // Stereo 44.1 kHz: the server downmixes and resamples.
  const std::string wav = WriteAudio("talk.wav", 5.0, 44100, 2);
  const std::string out = dir_ + "/talk.npz", jsonl = dir_ + "/talk.jsonl";
  testing::CommandResult result = Client({"stream", "--audio=" + wav, "--out=" + out, "--jsonl=" + jsonl,
                                          "--as_fast_as_possible", "--json", "--seed=3"});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  absl::StatusOr<motion::MotionClip> clip = motion::ReadBeat2Npz(out);
  ASSERT_TRUE(clip.ok()) << clip.status();
  EXPECT_EQ(clip->num_frames, 150);
  EXPECT_EQ(clip->poses.size(), 150u * 165);

  nlohmann::json summary = LastJsonLine(result.stdout_text);
  ASSERT_TRUE(summary.is_object()) << result.stdout_text;
  EXPECT_EQ(summary["command"], "stream");
  EXPECT_EQ(summary["frames"], 150);
  EXPECT_NEAR(summary["audio_seconds"].get<double>(), 5.0, 1e-6);
  EXPECT_GT(summary["server_compute_seconds"].get<double>(), 0.0);

  absl::StatusOr<std::string> lines = ReadFileToString(jsonl);
  ASSERT_TRUE(lines.ok()) << lines.status();
  std::vector<std::string> frames = absl::StrSplit(*lines, '\n', absl::SkipEmpty());
  ASSERT_EQ(frames.size(), 150u);
  for (size_t i = 0; i < frames.size(); i += 37) {
    nlohmann::json frame = nlohmann::json::parse(frames[i], nullptr, false);
    ASSERT_TRUE(frame.is_object()) << frames[i];
    EXPECT_EQ(frame["index"], i) << frames[i];
  }
}

TEST_F(ClientTest, StreamHonoursSeedAndOutputOptions) {
  const std::string wav = WriteAudio("talk.flac", 4.0, 16000, 1, audio::AudioFileFormat::kFlac);
  auto run = [&](const std::string& name, std::vector<std::string> extra) {
    std::vector<std::string> args = {"stream", "--audio=" + wav, "--out=" + dir_ + "/" + name,
                                     "--as_fast_as_possible"};
    args.insert(args.end(), extra.begin(), extra.end());
    testing::CommandResult result = Client(args);
    EXPECT_EQ(result.exit_code, 0) << result.stderr_text;
    absl::StatusOr<motion::MotionClip> clip = motion::ReadBeat2Npz(dir_ + "/" + name);
    EXPECT_TRUE(clip.ok()) << clip.status();
    return clip.ok() ? *clip : motion::MotionClip();
  };
  const motion::MotionClip a = run("a.npz", {"--seed=7"});
  const motion::MotionClip again = run("again.npz", {"--seed=7"});
  const motion::MotionClip other = run("other.npz", {"--seed=8"});
  ASSERT_EQ(a.num_frames, 120);
  EXPECT_EQ(a.poses, again.poses) << "the same seed reproduces the motion";
  EXPECT_NE(a.poses, other.poses) << "another seed gives other motion";

  // rot6d frames are turned back into the npz's axis-angle: same motion.
  const motion::MotionClip rot6d = run("rot6d.npz", {"--seed=7", "--rotation=rot6d"});
  ASSERT_EQ(rot6d.poses.size(), a.poses.size());
  double max_difference = 0;
  for (size_t i = 0; i < a.poses.size(); ++i) {
    max_difference = std::max(max_difference, static_cast<double>(std::abs(a.poses[i] - rot6d.poses[i])));
  }
  EXPECT_LT(max_difference, 1e-3);

  // Without the face the npz still has every key, with a neutral face.
  const motion::MotionClip faceless = run("faceless.npz", {"--seed=7", "--omit_face"});
  ASSERT_EQ(faceless.num_frames, 120);
  for (float e : faceless.expressions) ASSERT_EQ(e, 0.0f);
  for (int f = 0; f < faceless.num_frames; ++f) {
    for (int k = 0; k < 3; ++k) ASSERT_EQ(faceless.poses[f * 165 + 22 * 3 + k], 0.0f) << "jaw of frame " << f;
  }
}

// A connection cut mid-stream (--drop_after_frames) resumes the session
// from its latest resume token: the file holds every frame once, and the
// motion equals an uncut stream's. 44.1 kHz stereo: the replay restarts the
// server's resampler.
TEST_F(ClientTest, AStreamWhoseConnectionIsCutResumesWithEveryFrameOnce) {
  const std::string wav = WriteAudio("talk.wav", 9.0, 44100, 2);
  for (const std::string profile : {"low_latency", "live"}) {
    SCOPED_TRACE(profile);
    testing::CommandResult whole =
        Client({"stream", "--audio=" + wav, "--out=" + dir_ + "/whole.npz", "--as_fast_as_possible", "--seed=4",
                "--profile=" + profile});
    ASSERT_EQ(whole.exit_code, 0) << whole.stderr_text;
    testing::CommandResult cut =
        Client({"stream", "--audio=" + wav, "--out=" + dir_ + "/cut.npz", "--as_fast_as_possible", "--seed=4",
                "--profile=" + profile, "--drop_after_frames=100", "--json"});
    ASSERT_EQ(cut.exit_code, 0) << cut.stderr_text;
    EXPECT_THAT(cut.stderr_text, HasSubstr("connection lost"));
    EXPECT_THAT(cut.stderr_text, HasSubstr("resumed after 1 dropped connection"));
    EXPECT_EQ(LastJsonLine(cut.stdout_text)["reconnects"], 1);
    absl::StatusOr<motion::MotionClip> a = motion::ReadBeat2Npz(dir_ + "/whole.npz");
    absl::StatusOr<motion::MotionClip> b = motion::ReadBeat2Npz(dir_ + "/cut.npz");
    ASSERT_TRUE(a.ok() && b.ok());
    ASSERT_EQ(b->num_frames, 270);
    ASSERT_EQ(a->poses.size(), b->poses.size());
    double max_difference = 0;
    for (size_t i = 0; i < a->poses.size(); ++i) {
      max_difference = std::max(max_difference, static_cast<double>(std::abs(a->poses[i] - b->poses[i])));
    }
    EXPECT_LT(max_difference, 1e-3);
  }
}

// A BVH reference and a part's own reference go from files to the server,
// which reports the parts that follow a reference.
TEST_F(ClientTest, StreamTakesBvhAndPartWiseStyleReferences) {
  const std::string wav = WriteAudio("talk.wav", 1.0, 16000, 1);
  ASSERT_TRUE(WriteStringToFile(dir_ + "/rig.bvh", testing::MinimalRigBvh(90, false)).ok());
  ASSERT_TRUE(WriteStringToFile(dir_ + "/fingers.BVH", testing::MinimalRigBvh(90, true)).ok());
  testing::CommandResult result =
      Client({"stream", "--audio=" + wav, "--out=" + dir_ + "/styled.npz", "--as_fast_as_possible", "--json",
              "--style=" + dir_ + "/rig.bvh", "--style_hands=" + dir_ + "/fingers.BVH"});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  EXPECT_THAT(result.stderr_text, HasSubstr("style from the reference: upper, hands, lower"));
  const nlohmann::json summary = LastJsonLine(result.stdout_text);
  EXPECT_EQ(summary["style_parts"], nlohmann::json({"upper", "hands", "lower"}));
  result = Client({"stream", "--audio=" + wav, "--out=" + dir_ + "/plain.npz", "--as_fast_as_possible"});
  ASSERT_EQ(result.exit_code, 0) << result.stderr_text;
  EXPECT_THAT(result.stderr_text, HasSubstr("style from the reference: none (the speaker's own style)"));
}

TEST_F(ClientTest, GenerateDoesAFolderAndAResumedRunSkipsFinishedFiles) {
  fs::create_directories(dir_ + "/in");
  WriteAudio("in/one.wav", 3.0, 16000, 1);
  WriteAudio("in/two.ogg", 2.0, 22050, 1, audio::AudioFileFormat::kOggVorbis);
  ASSERT_TRUE(WriteStringToFile(dir_ + "/in/notes.txt", "not audio").ok());
  const std::string out = dir_ + "/out";
  testing::CommandResult first = Client({"generate", "--audio=" + dir_ + "/in", "--out=" + out, "--json"});
  ASSERT_EQ(first.exit_code, 0) << first.stderr_text;
  nlohmann::json summary = LastJsonLine(first.stdout_text);
  EXPECT_EQ(summary["files"], 2);
  EXPECT_EQ(summary["generated"], 2);
  EXPECT_EQ(summary["frames"], 90 + 60);
  absl::StatusOr<motion::MotionClip> one = motion::ReadBeat2Npz(out + "/one.npz");
  absl::StatusOr<motion::MotionClip> two = motion::ReadBeat2Npz(out + "/two.npz");
  ASSERT_TRUE(one.ok()) << one.status();
  ASSERT_TRUE(two.ok()) << two.status();
  EXPECT_EQ(one->num_frames, 90);
  EXPECT_EQ(two->num_frames, 60);

  testing::CommandResult resumed = Client({"generate", "--audio=" + dir_ + "/in", "--out=" + out, "--json"});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.stderr_text;
  summary = LastJsonLine(resumed.stdout_text);
  EXPECT_EQ(summary["skipped"], 2);
  EXPECT_EQ(summary["generated"], 0);
}

TEST_F(ClientTest, StreamAndGenerateWriteBvhAndGlbByExtension) {
  const std::string wav = WriteAudio("talk.wav", 3.0, 16000, 1);
  for (const char* name : {"a.npz", "a.bvh", "a.glb"}) {
    const testing::CommandResult result =
        Client({"stream", "--audio=" + wav, "--out=" + dir_ + "/" + name, "--as_fast_as_possible", "--seed=7"});
    ASSERT_EQ(result.exit_code, 0) << name << ": " << result.stderr_text;
  }
  absl::StatusOr<motion::MotionClip> npz = motion::ReadBeat2Npz(dir_ + "/a.npz");
  ASSERT_TRUE(npz.ok()) << npz.status();
  ASSERT_EQ(npz->num_frames, 90);
  // The same seed's motion: the BVH's root is the npz's pelvis path, in
  // centimetres (rest height plus trans).
  absl::StatusOr<std::string> bvh_text = ReadFileToString(dir_ + "/a.bvh");
  ASSERT_TRUE(bvh_text.ok()) << bvh_text.status();
  absl::StatusOr<data::BvhMotion> bvh = data::ParseBvh(*bvh_text, "a.bvh");
  ASSERT_TRUE(bvh.ok()) << bvh.status();
  EXPECT_EQ(bvh->joints.size(), 55u);
  ASSERT_EQ(bvh->num_frames, 90);
  for (int t = 0; t < bvh->num_frames; ++t) {
    for (int k = 0; k < 3; ++k) {
      const double pelvis = motion::SmplxSkeleton::Default().rest_joints()[k];
      ASSERT_NEAR(bvh->values[t * bvh->channels_per_frame + k], 100.0 * (pelvis + npz->trans[3 * t + k]), 1e-3) << t;
    }
  }
  absl::StatusOr<std::string> glb = ReadFileToString(dir_ + "/a.glb");
  ASSERT_TRUE(glb.ok()) << glb.status();
  EXPECT_TRUE(motion::CheckGlbContainer(*glb, "a.glb").ok());

  // generate: a folder in one format, or one named file.
  fs::create_directories(dir_ + "/in");
  WriteAudio("in/one.wav", 2.0, 16000, 1);
  testing::CommandResult folder =
      Client({"generate", "--audio=" + dir_ + "/in", "--out=" + dir_ + "/out", "--format=bvh"});
  ASSERT_EQ(folder.exit_code, 0) << folder.stderr_text;
  absl::StatusOr<std::string> one = ReadFileToString(dir_ + "/out/one.bvh");
  ASSERT_TRUE(one.ok()) << one.status();
  absl::StatusOr<data::BvhMotion> one_bvh = data::ParseBvh(*one, "one.bvh");
  ASSERT_TRUE(one_bvh.ok()) << one_bvh.status();
  EXPECT_EQ(one_bvh->num_frames, 60);
  testing::CommandResult file = Client({"generate", "--audio=" + dir_ + "/in/one.wav", "--out=" + dir_ + "/one.glb"});
  ASSERT_EQ(file.exit_code, 0) << file.stderr_text;
  absl::StatusOr<std::string> one_glb = ReadFileToString(dir_ + "/one.glb");
  ASSERT_TRUE(one_glb.ok()) << one_glb.status();
  EXPECT_TRUE(motion::CheckGlbContainer(*one_glb, "one.glb").ok());
}

TEST_F(ClientTest, InfoAndHealthDescribeTheServer) {
  testing::CommandResult info = Client({"info", "--json"});
  ASSERT_EQ(info.exit_code, 0) << info.stderr_text;
  EXPECT_THAT(info.stdout_text, HasSubstr("profile quality: window 128 frames, hop 96, 8 locked tokens, 18 steps"));
  EXPECT_THAT(info.stdout_text, HasSubstr("profile low_latency"));
  EXPECT_THAT(info.stdout_text, HasSubstr("health: live SERVING, ready SERVING"));
  nlohmann::json summary = LastJsonLine(info.stdout_text);
  EXPECT_GE(summary["speakers"].get<int>(), 1);
  EXPECT_EQ(summary["device"], "cpu");

  testing::CommandResult live = Client({"health"});
  EXPECT_EQ(live.exit_code, 0) << live.stderr_text;
  EXPECT_EQ(live.stdout_text, "SERVING\n");
  testing::CommandResult ready = Client({"health", "--service=persona.v1.GestureService"});
  EXPECT_EQ(ready.exit_code, 0) << ready.stderr_text;
  EXPECT_EQ(ready.stdout_text, "SERVING\n");
}

TEST_F(ClientTest, BadInputFailsWithAMessageNamingWhatIsWrong) {
  const std::string wav = WriteAudio("talk.wav", 1.0, 16000, 1);
  // Two inputs whose results would share one output name.
  std::filesystem::create_directories(dir_ + "/twins");
  WriteAudio("twins/talk.wav", 1.0, 16000, 1);
  WriteAudio("twins/talk.flac", 1.0, 16000, 1, audio::AudioFileFormat::kFlac);
  ASSERT_TRUE(WriteStringToFile(dir_ + "/bad.bvh", "not a bvh").ok());
  struct Case {
    std::vector<std::string> args;
    int exit_code;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"stream", "--audio=" + dir_ + "/missing.wav", "--out=" + dir_ + "/x.npz"}, 1, "missing.wav"},
      {{"stream", "--audio=" + wav}, 2, "--out"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.npz", "--profile=fast"}, 2, "--profile"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.npz", "--rotation=quaternion"}, 2, "--rotation"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.npz", "--speaker=nobody", "--as_fast_as_possible"},
       1,
       "nobody"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.npz", "--style=" + wav, "--as_fast_as_possible"},
       2,
       "a style reference is a BEAT2 .npz or a .bvh file, not '.wav'"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.npz", "--style=" + dir_ + "/bad.bvh",
        "--as_fast_as_possible"},
       1,
       "style.bvh:1: expected 'HIERARCHY'"},
      {{"generate", "--audio=" + dir_ + "/nowhere", "--out=" + dir_ + "/out"}, 1, "nowhere"},
      {{"generate", "--audio=" + dir_ + "/twins", "--out=" + dir_ + "/twins_out"}, 2, "would both write talk.npz"},
      // Found before streaming, not after.
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/no/such/dir/x.npz"}, 1, "no directory"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.npz", "--chunk_ms=0"}, 2, "--chunk_ms"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.npz", "--tls_cert=" + wav}, 1, "--tls_key"},
      {{"stream", "--audio=" + wav, "--out=" + dir_ + "/x.fbx"}, 2, "must end in .npz (BEAT2), .bvh or .glb"},
      {{"generate", "--audio=" + wav, "--out=" + dir_ + "/out", "--format=fbx"}, 2, "unknown motion format 'fbx'"},
      {{"dance"}, 2, "unknown command 'dance'"},
  };
  for (const Case& c : cases) {
    testing::CommandResult result = Client(c.args);
    EXPECT_EQ(result.exit_code, c.exit_code) << c.args[0] << " " << c.args.back() << ": " << result.stderr_text;
    EXPECT_THAT(result.stderr_text, HasSubstr(c.message)) << c.args.back();
  }
  // The server survived every one of them.
  testing::CommandResult live = Client({"health"});
  EXPECT_EQ(live.exit_code, 0) << live.stderr_text;
}

TEST(ClientWithoutServerTest, AnUnreachableServerFailsWithinTheDeadline) {
  testing::CommandResult result = testing::RunCommand(
      {testing::BinaryDir() + "/persona-client", "info", "--server=127.0.0.1:1", "--timeout_seconds=2"},
      absl::Seconds(60));
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_THAT(result.stderr_text, HasSubstr("GetModelInfo failed"));
}

}  // namespace
}  // namespace persona
