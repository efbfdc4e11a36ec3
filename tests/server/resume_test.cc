// Resuming a stream whose connection dropped: two in-process replicas that
// share a resume key and load the same model (random small weights). A
// stream cut off on one continues on the other from its latest resume
// token, and the frames the client ends up with are exactly those of a
// stream that never dropped: none lost, none repeated, the same values.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <thread>

#include "core/model/torch_gesture_model.h"
#include "core/util/file_io.h"
#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/server_app.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/http_get.h"
#include "tests/testing/random_model.h"

namespace persona::server {
namespace {

using persona::v1::StreamGesturesRequest;
using persona::v1::StreamGesturesResponse;
using ::testing::HasSubstr;

// Speech-like audio with pauses, as PCM s16le at 16 kHz.
std::string TestPcm(double seconds) {
  std::string bytes;
  const int64_t n = std::llround(seconds * 16000);
  for (int64_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / 16000;
    const bool pause = std::fmod(t, 4.0) > 3.0;
    const double envelope = pause ? 0.0 : 0.1 + 0.2 * (0.5 + 0.5 * std::sin(2 * M_PI * 1.7 * t));
    const int16_t v = static_cast<int16_t>(std::lrint(envelope * std::sin(2 * M_PI * 190 * t) * 32767));
    char two[2];
    std::memcpy(two, &v, 2);
    bytes.append(two, 2);
  }
  return bytes;
}

persona::v1::SessionConfig Config(persona::v1::Profile profile, uint64_t seed = 11) {
  persona::v1::SessionConfig config;
  config.mutable_audio()->set_sample_rate_hz(16000);
  config.mutable_audio()->set_encoding(persona::v1::AUDIO_ENCODING_PCM_S16LE);
  config.mutable_options()->set_profile(profile);
  config.mutable_options()->set_seed(seed);
  return config;
}

// What a client kept of one connection.
struct Received {
  grpc::Status status;
  persona::v1::SessionStarted started;
  std::vector<persona::v1::MotionFrame> frames;
  std::vector<persona::v1::ResumePoint> resume_points;
};

// Sends `config` and `pcm` (in 20 ms chunks, as fast as the server takes
// them) and reads; with `drop_after_resume_points` > 0, cancels the call
// (a dropped connection) once that many resume points have arrived.
Received Stream(persona::v1::GestureService::Stub& stub, const persona::v1::SessionConfig& config,
                const std::string& pcm, int drop_after_resume_points = 0) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  auto stream = stub.StreamGestures(&context);
  std::thread writer([&] {
    StreamGesturesRequest first;
    *first.mutable_config() = config;
    if (!stream->Write(first)) return;
    for (size_t offset = 0; offset < pcm.size(); offset += 640) {
      StreamGesturesRequest chunk;
      chunk.mutable_audio()->set_data(pcm.substr(offset, 640));
      if (!stream->Write(chunk)) return;
    }
    StreamGesturesRequest end;
    end.mutable_end_of_audio();
    if (stream->Write(end)) stream->WritesDone();
  });
  Received received;
  StreamGesturesResponse response;
  while (stream->Read(&response)) {
    if (response.has_started()) received.started = response.started();
    for (const auto& frame : response.frames().frames()) received.frames.push_back(frame);
    if (response.has_resume()) {
      received.resume_points.push_back(response.resume());
      if (drop_after_resume_points > 0 && static_cast<int>(received.resume_points.size()) == drop_after_resume_points) {
        context.TryCancel();
      }
    }
  }
  writer.join();
  received.status = stream->Finish();
  return received;
}

// A config that resumes from the latest point `received` got.
persona::v1::SessionConfig ResumeConfig(persona::v1::SessionConfig config, const Received& received) {
  config.mutable_resume()->set_token(received.resume_points.back().token());
  config.mutable_resume()->set_next_frame_index(received.frames.size());
  return config;
}

std::string ReplayedPcm(const std::string& pcm, const Received& received) {
  return pcm.substr(2 * received.resume_points.back().audio_sample());
}

void ExpectSameFrame(const persona::v1::MotionFrame& got, const persona::v1::MotionFrame& want) {
  ASSERT_EQ(got.index(), want.index());
  EXPECT_EQ(got.time_code_seconds(), want.time_code_seconds());
  const auto same = [&](const auto& a, const auto& b, const char* field) {
    ASSERT_EQ(a.size(), b.size()) << field;
    for (int i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-5) << field << " " << i << " of frame " << want.index();
  };
  same(got.body_pose(), want.body_pose(), "body_pose");
  same(got.hand_pose(), want.hand_pose(), "hand_pose");
  same(got.global_orient(), want.global_orient(), "global_orient");
  same(got.jaw_pose(), want.jaw_pose(), "jaw_pose");
  same(got.expressions(), want.expressions(), "expressions");
  same(got.transl(), want.transl(), "transl");
}

class ResumeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string dir = testing::MakeTempDir("resume_model");
    ASSERT_TRUE(testing::WriteRandomModelDirectory(testing::SmallTestConfig(), 5, dir).ok());
    const std::string key_file = dir + "/resume.key";
    ASSERT_TRUE(WriteStringToFile(key_file, "0123456789abcdef0123456789abcdef-shared").ok());
    for (int replica = 0; replica < kReplicas; ++replica) {
      auto model = model::LoadGestureModel(dir, {});
      ASSERT_TRUE(model.ok()) << model.status();
      ServerOptions options;
      options.listen_address = "127.0.0.1";
      options.port = 0;
      options.metrics_port = replica == 1 ? 0 : -1;
      options.idle_timeout_seconds = 10;
      // A resume opens a live stream beside the one it replaces; admission
      // (the engine tests' subject) must not refuse it on a loaded machine.
      options.max_live_busy_share = 0;
      // Replicas 0, 1 and 3 share a key; replica 2 resumes nothing; replica
      // 3 holds one session at a time.
      if (replica != 2) options.resume_key_file = key_file;
      if (replica == 2) options.resume_window_seconds = 0;
      if (replica == 3) options.max_sessions = 1;
      auto app = ServerApp::Start(options, *std::move(model));
      ASSERT_TRUE(app.ok()) << app.status();
      apps_[replica] = app->release();
    }
  }
  static void TearDownTestSuite() {
    for (ServerApp*& app : apps_) {
      delete app;
      app = nullptr;
    }
  }
  std::unique_ptr<persona::v1::GestureService::Stub> Stub(int replica) {
    return persona::v1::GestureService::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(apps_[replica]->grpc_port()), grpc::InsecureChannelCredentials()));
  }

  // persona_stream_resumes_total on replica 1.
  static double ResumesCounted() {
    auto response = testing::HttpGet("127.0.0.1", apps_[1]->metrics_port(), "/metrics");
    if (!response.ok()) return -1;
    const std::string name = "\npersona_stream_resumes_total ";
    const size_t at = response->find(name);
    return at == std::string::npos ? -1 : std::stod(response->substr(at + name.size()));
  }

  static constexpr int kReplicas = 4;
  static ServerApp* apps_[kReplicas];
};

ServerApp* ResumeTest::apps_[kReplicas] = {nullptr, nullptr, nullptr, nullptr};

TEST_F(ResumeTest, ADroppedStreamContinuesOnAnotherReplicaWithTheFramesItWouldHaveHad) {
  const std::string pcm = TestPcm(10.0);
  const size_t total_frames = 300;
  auto first_replica = Stub(0), second_replica = Stub(1);
  for (persona::v1::Profile profile :
       {persona::v1::PROFILE_QUALITY, persona::v1::PROFILE_LOW_LATENCY, persona::v1::PROFILE_LIVE}) {
    SCOPED_TRACE(persona::v1::Profile_Name(profile));
    const persona::v1::SessionConfig config = Config(profile);
    const Received reference = Stream(*first_replica, config, pcm);
    ASSERT_TRUE(reference.status.ok()) << reference.status.error_message();
    ASSERT_EQ(reference.frames.size(), total_frames);
    ASSERT_GE(reference.resume_points.size(), 2u);
    for (const auto& point : reference.resume_points) {
      EXPECT_GT(point.token().size(), 0u);
      EXPECT_LE(point.token().size(), 8u * 1024);
      EXPECT_EQ(point.valid_for_seconds(), 30);
    }

    // The connection drops after the second resume point (frames sent after
    // it, before the cancellation arrived, count as received).
    const Received dropped = Stream(*first_replica, config, pcm, /*drop_after_resume_points=*/2);
    EXPECT_EQ(dropped.status.error_code(), grpc::StatusCode::CANCELLED);
    ASSERT_EQ(dropped.resume_points.size(), 2u);
    ASSERT_LT(dropped.frames.size(), total_frames);
    EXPECT_GE(dropped.frames.size(), dropped.resume_points.back().next_frame_index());

    const double resumes_before = ResumesCounted();
    const Received resumed =
        Stream(*second_replica, ResumeConfig(config, dropped), ReplayedPcm(pcm, dropped));
    ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
    EXPECT_EQ(ResumesCounted(), resumes_before + 1);
    EXPECT_EQ(resumed.started.first_frame_index(), dropped.frames.size());
    std::vector<persona::v1::MotionFrame> all = dropped.frames;
    all.insert(all.end(), resumed.frames.begin(), resumed.frames.end());
    ASSERT_EQ(all.size(), total_frames) << "frames lost or repeated across the reconnect";
    for (size_t i = 0; i < all.size(); ++i) ExpectSameFrame(all[i], reference.frames[i]);
  }
}

TEST_F(ResumeTest, ATokenThatCannotResumeGetsAClearError) {
  const std::string pcm = TestPcm(8.0);
  auto first_replica = Stub(0);
  const persona::v1::SessionConfig config = Config(persona::v1::PROFILE_LOW_LATENCY);
  const Received dropped = Stream(*first_replica, config, pcm, /*drop_after_resume_points=*/3);
  ASSERT_EQ(dropped.resume_points.size(), 3u);
  const std::string replay = ReplayedPcm(pcm, dropped);

  struct Case {
    std::string name;
    int replica;
    persona::v1::SessionConfig config;
    grpc::StatusCode code;
    std::string message;
  };
  std::vector<Case> cases;
  persona::v1::SessionConfig forged = ResumeConfig(config, dropped);
  (*forged.mutable_resume()->mutable_token())[40] ^= 1;
  cases.push_back({"forged", 1, forged, grpc::StatusCode::INVALID_ARGUMENT, "does not verify"});
  cases.push_back({"other settings", 1, ResumeConfig(Config(persona::v1::PROFILE_LOW_LATENCY, 12), dropped),
                   grpc::StatusCode::INVALID_ARGUMENT, "differ from those the stream began with"});
  persona::v1::SessionConfig behind = ResumeConfig(config, dropped);
  behind.mutable_resume()->set_next_frame_index(dropped.resume_points.back().next_frame_index() - 1);
  cases.push_back({"frames missing", 1, behind, grpc::StatusCode::INVALID_ARGUMENT, "before the token's frame"});
  // Low latency: a token every window (16 frames), so the client cannot have
  // received more than one hop past the latest token's frame.
  persona::v1::SessionConfig ahead = ResumeConfig(config, dropped);
  ahead.mutable_resume()->set_next_frame_index(dropped.resume_points.back().next_frame_index() + 17);
  cases.push_back({"frames past the next token", 1, ahead, grpc::StatusCode::INVALID_ARGUMENT,
                   "is past the frames sent before the next token (at most"});
  cases.push_back({"resume off", 2, ResumeConfig(config, dropped), grpc::StatusCode::FAILED_PRECONDITION,
                   "does not resume streams"});
  for (const Case& c : cases) {
    const Received refused = Stream(*Stub(c.replica), c.config, replay);
    EXPECT_EQ(refused.status.error_code(), c.code) << c.name << ": " << refused.status.error_message();
    EXPECT_THAT(refused.status.error_message(), HasSubstr(c.message)) << c.name;
    EXPECT_TRUE(refused.frames.empty()) << c.name;
  }
  // The untouched token still resumes after all that.
  const Received resumed = Stream(*Stub(1), ResumeConfig(config, dropped), replay);
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
  EXPECT_EQ(dropped.frames.size() + resumed.frames.size(), 240u);
}

// A connection that dropped without the server noticing still holds its
// session (and, on a full replica, the last slot): the resume ends it.
TEST_F(ResumeTest, AResumeEndsTheCallItReplacesAndTakesItsSlot) {
  const std::string pcm = TestPcm(8.0);
  const persona::v1::SessionConfig config = Config(persona::v1::PROFILE_LOW_LATENCY);
  auto full_replica = Stub(3);  // max_sessions 1
  grpc::ClientContext stale_context;
  auto stale = full_replica->StreamGestures(&stale_context);
  StreamGesturesRequest first;
  *first.mutable_config() = config;
  ASSERT_TRUE(stale->Write(first));
  // Five of the eight seconds, no end of audio: the session waits for more.
  for (size_t offset = 0; offset < pcm.size() * 5 / 8; offset += 640) {
    StreamGesturesRequest chunk;
    chunk.mutable_audio()->set_data(pcm.substr(offset, 640));
    ASSERT_TRUE(stale->Write(chunk));
  }
  Received before;
  StreamGesturesResponse response;
  while (before.resume_points.size() < 2 && stale->Read(&response)) {
    for (const auto& frame : response.frames().frames()) before.frames.push_back(frame);
    if (response.has_resume()) before.resume_points.push_back(response.resume());
  }
  ASSERT_EQ(before.resume_points.size(), 2u);
  // The stale call neither sends nor cancels: as if its network had gone.
  const Received resumed = Stream(*full_replica, ResumeConfig(config, before), ReplayedPcm(pcm, before));
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
  EXPECT_EQ(before.frames.size() + resumed.frames.size(), 240u);
  while (stale->Read(&response)) {
  }
  const grpc::Status ended = stale->Finish();
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::ABORTED) << ended.error_message();
  EXPECT_THAT(ended.error_message(), HasSubstr("continued on a new connection"));
}

}  // namespace
}  // namespace persona::server
