// persona-server in-process on port 0 with the small model (random
// weights): the real fixture utterance, every bad input with its code while a
// healthy stream runs beside it, concurrency, Generate, and /metrics.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "core/audio/audio_file.h"
#include "core/model/torch_gesture_model.h"
#include "core/motion/motion_clip.h"
#include "proto/grpc/health/v1/health.grpc.pb.h"
#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/server_app.h"
#include "tests/server/generate_upload.h"
#include "tests/testing/bvh_rig.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/random_model.h"
#include "tests/testing/status_matchers.h"

namespace persona::server {
namespace {

using persona::v1::StreamGesturesRequest;
using persona::v1::StreamGesturesResponse;
using ::testing::HasSubstr;

std::vector<float> Tone(double seconds, int rate = 16000) {
  std::vector<float> samples(static_cast<size_t>(std::llround(seconds * rate)));
  for (size_t i = 0; i < samples.size(); ++i) {
    const double t = static_cast<double>(i) / rate;
    samples[i] = static_cast<float>((0.1 + 0.2 * (0.5 + 0.5 * std::sin(2 * M_PI * 2 * t))) * std::sin(2 * M_PI * 180 * t));
  }
  return samples;
}

std::string S16(const std::vector<float>& samples) {
  std::string bytes(samples.size() * 2, '\0');
  for (size_t i = 0; i < samples.size(); ++i) {
    const int16_t v = static_cast<int16_t>(std::lrint(std::max(-1.0f, std::min(1.0f, samples[i])) * 32767));
    std::memcpy(&bytes[2 * i], &v, 2);
  }
  return bytes;
}

StreamGesturesRequest Config(int rate = 16000, persona::v1::AudioEncoding encoding = persona::v1::AUDIO_ENCODING_PCM_S16LE) {
  StreamGesturesRequest request;
  request.mutable_config()->mutable_audio()->set_sample_rate_hz(rate);
  request.mutable_config()->mutable_audio()->set_encoding(encoding);
  return request;
}

StreamGesturesRequest Audio(std::string bytes) {
  StreamGesturesRequest request;
  request.mutable_audio()->set_data(std::move(bytes));
  return request;
}

StreamGesturesRequest End() {
  StreamGesturesRequest request;
  request.mutable_end_of_audio();
  return request;
}

struct StreamOutcome {
  grpc::Status status;
  bool started = false;
  std::vector<uint64_t> indices;
  persona::v1::StreamSummary summary;
  persona::v1::SessionStarted started_message;
};

// Sends `messages` (audio split in `chunk_bytes` pieces) and reads to the end.
StreamOutcome RunStream(persona::v1::GestureService::Stub& stub, const std::vector<StreamGesturesRequest>& messages) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  auto stream = stub.StreamGestures(&context);
  std::thread writer([&] {
    for (const auto& message : messages) {
      if (!stream->Write(message)) break;
    }
    stream->WritesDone();
  });
  StreamOutcome outcome;
  StreamGesturesResponse response;
  while (stream->Read(&response)) {
    if (response.has_started()) {
      outcome.started = true;
      outcome.started_message = response.started();
    }
    for (const auto& frame : response.frames().frames()) outcome.indices.push_back(frame.index());
    if (response.has_summary()) outcome.summary = response.summary();
  }
  writer.join();
  outcome.status = stream->Finish();
  return outcome;
}

std::vector<StreamGesturesRequest> Chunked(StreamGesturesRequest config, const std::string& bytes, size_t chunk) {
  std::vector<StreamGesturesRequest> messages = {std::move(config)};
  for (size_t offset = 0; offset < bytes.size(); offset += chunk) messages.push_back(Audio(bytes.substr(offset, chunk)));
  messages.push_back(End());
  return messages;
}

void ExpectContiguous(const StreamOutcome& outcome, size_t expected) {
  ASSERT_TRUE(outcome.status.ok()) << outcome.status.error_message();
  ASSERT_EQ(outcome.indices.size(), expected);
  for (size_t i = 0; i < outcome.indices.size(); ++i) ASSERT_EQ(outcome.indices[i], i);
  EXPECT_EQ(outcome.summary.frames(), expected);
}

std::string HttpGet(int port, const std::string& path) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return "";
  }
  const std::string request = "GET " + path + " HTTP/1.1\r\nHost: localhost\r\n\r\n";
  send(fd, request.data(), request.size(), 0);
  std::string response;
  char buffer[8192];
  ssize_t n;
  while ((n = recv(fd, buffer, sizeof(buffer), 0)) > 0) response.append(buffer, static_cast<size_t>(n));
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

// Parses Prometheus text into name{labels} -> value.
std::map<std::string, double> ParseMetrics(const std::string& text) {
  std::map<std::string, double> values;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    if (line.empty() || line[0] == '#') continue;
    const size_t space = line.rfind(' ');
    double value = 0;
    EXPECT_TRUE(absl::SimpleAtod(line.substr(space + 1), &value)) << "unparsable metric line: " << line;
    values[std::string(line.substr(0, space))] = value;
  }
  return values;
}

class ServerIntegrationTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // Through a model directory, as operators deploy: exercises loading.
    const std::string dir = testing::MakeTempDir("server_model");
    ASSERT_TRUE(testing::WriteRandomModelDirectory(testing::SmallTestConfig(), 3, dir).ok());
    auto model = model::LoadGestureModel(dir, {});
    ASSERT_TRUE(model.ok()) << model.status();
    ServerOptions options;
    options.listen_address = "127.0.0.1";
    options.port = 0;
    options.metrics_port = 0;
    options.max_chunk_bytes = 64 << 10;
    options.idle_timeout_seconds = 2;
    options.max_sessions = 16;
    options.max_upload_bytes = 768 << 10;
    options.max_total_upload_bytes = 1 << 20;
    // Admission by capacity is the engine tests' subject; here eight streams
    // open at once, which a loaded CI machine, measuring this model slow at
    // start, would rightly refuse in part.
    options.max_live_busy_share = 0;
    auto app = ServerApp::Start(options, *std::move(model));
    ASSERT_TRUE(app.ok()) << app.status();
    app_ = app->release();
  }
  static void TearDownTestSuite() {
    delete app_;
    app_ = nullptr;
  }
  void SetUp() override {
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(app_->grpc_port()), grpc::InsecureChannelCredentials());
    stub_ = persona::v1::GestureService::NewStub(channel_);
  }

  static ServerApp* app_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<persona::v1::GestureService::Stub> stub_;
};

ServerApp* ServerIntegrationTest::app_ = nullptr;

TEST_F(ServerIntegrationTest, TheRealFixtureUtteranceYieldsOneFramePerThirtiethOfASecond) {
  PERSONA_REQUIRE_FIXTURE(wav, "2_scott_0_1_1.wav");
  auto audio = audio::ReadAudioFile(wav);
  ASSERT_TRUE(audio.ok()) << audio.status();
  ASSERT_EQ(audio->sample_rate_hz, 16000);
  const std::string bytes(reinterpret_cast<const char*>(audio->samples.data()), audio->samples.size() * 4);
  auto outcome = RunStream(*stub_, Chunked(Config(16000, persona::v1::AUDIO_ENCODING_PCM_F32LE), bytes, 32000));
  // 1,025,558 samples = 64.097 s -> round(30 x 64.097) = 1923 frames.
  ExpectContiguous(outcome, 1923);
  EXPECT_NEAR(outcome.summary.audio_seconds(), 1025558 / 16000.0, 1e-6);
}

TEST_F(ServerIntegrationTest, EachBadInputGetsItsCodeWhileAHealthyStreamCompletes) {
  StreamOutcome healthy;
  std::thread healthy_thread([&] { healthy = RunStream(*stub_, Chunked(Config(), S16(Tone(8.0)), 3200)); });

  struct Case {
    std::string name;
    std::vector<StreamGesturesRequest> messages;
    grpc::StatusCode code;
    std::string message;
  };
  StreamGesturesRequest unknown_speaker = Config();
  unknown_speaker.mutable_config()->mutable_options()->set_speaker_id("99");
  StreamGesturesRequest bad_encoding = Config();
  bad_encoding.mutable_config()->mutable_audio()->set_encoding(persona::v1::AUDIO_ENCODING_UNSPECIFIED);
  StreamGesturesRequest bad_style = Config();
  bad_style.mutable_config()->mutable_options()->mutable_style()->set_beat2_npz("PK\x03\x04 not a zip");
  StreamGesturesRequest wrong_shape = Config();
  auto* clip = wrong_shape.mutable_config()->mutable_options()->mutable_style()->mutable_clip();
  clip->set_num_frames(10);
  for (int i = 0; i < 10 * 160; ++i) clip->add_poses(0.0f);  // 160 per frame, not 165.
  StreamGesturesRequest huge_channel_count = Config();
  huge_channel_count.mutable_config()->mutable_audio()->set_num_channels(0x80000000u);  // Negative as an int.
  const float nan = std::nanf("");
  const std::string nan_bytes(reinterpret_cast<const char*>(&nan), 4);
  const std::vector<Case> cases = {
      {"no config first", {Audio("abcd")}, grpc::StatusCode::FAILED_PRECONDITION, "first message"},
      {"unknown speaker", {unknown_speaker}, grpc::StatusCode::INVALID_ARGUMENT, "unknown speaker_id '99'"},
      {"unsupported sample rate", {Config(96000)}, grpc::StatusCode::INVALID_ARGUMENT, "sample_rate_hz 96000"},
      {"unsupported encoding", {bad_encoding}, grpc::StatusCode::INVALID_ARGUMENT, "audio.encoding"},
      {"channel count past int", {huge_channel_count}, grpc::StatusCode::INVALID_ARGUMENT,
       "audio.num_channels 2147483648"},
      {"odd s16 byte count", {Config(), Audio("abc"), End()}, grpc::StatusCode::INVALID_ARGUMENT, "byte"},
      {"NaN samples", {Config(16000, persona::v1::AUDIO_ENCODING_PCM_F32LE), Audio(nan_bytes)},
       grpc::StatusCode::INVALID_ARGUMENT, "nan"},
      {"malformed style clip", {bad_style}, grpc::StatusCode::INVALID_ARGUMENT, "style.beat2_npz"},
      {"wrong-shape style clip", {wrong_shape}, grpc::StatusCode::INVALID_ARGUMENT, "style.clip.poses"},
      {"chunk over the limit", {Config(), Audio(std::string(70 << 10, '\0'))}, grpc::StatusCode::INVALID_ARGUMENT,
       "max_chunk_bytes"},
      {"audio after end of audio", {Config(), Audio(S16(Tone(0.5))), End(), Audio("ab")},
       grpc::StatusCode::FAILED_PRECONDITION, "after EndOfAudio"},
      {"config twice", {Config(), Config()}, grpc::StatusCode::FAILED_PRECONDITION, "twice"},
  };
  for (const Case& c : cases) {
    auto outcome = RunStream(*stub_, c.messages);
    EXPECT_EQ(outcome.status.error_code(), c.code) << c.name << ": " << outcome.status.error_message();
    EXPECT_THAT(outcome.status.error_message(), HasSubstr(c.message)) << c.name;
  }
  healthy_thread.join();
  ExpectContiguous(healthy, 240);
}

// BVH references are retargeted on the server; each drives the styled parts
// it captures (fingers only when the rig has them), part_styles override
// `style` part by part, and SessionStarted says which parts follow a
// reference. Bad references name the field (and line) at fault.
TEST_F(ServerIntegrationTest, BvhAndPartWiseStylesReportTheirParts) {
  using persona::v1::BODY_PART_HANDS;
  using persona::v1::BODY_PART_LOWER;
  using persona::v1::BODY_PART_UPPER;
  const std::string with_fingers = testing::MinimalRigBvh(120, true);
  const std::string no_fingers = testing::MinimalRigBvh(120, false);
  auto parts_of = [](const StreamOutcome& outcome) {
    return std::vector<int>(outcome.started_message.style_parts().begin(),
                            outcome.started_message.style_parts().end());
  };
  StreamGesturesRequest bvh_style = Config();
  bvh_style.mutable_config()->mutable_options()->mutable_style()->set_bvh(no_fingers);
  StreamOutcome outcome = RunStream(*stub_, Chunked(bvh_style, S16(Tone(1.0)), 3200));
  ExpectContiguous(outcome, 30);
  EXPECT_EQ(parts_of(outcome), (std::vector<int>{BODY_PART_UPPER, BODY_PART_LOWER}));

  StreamGesturesRequest mixed = Config();
  mixed.mutable_config()->mutable_options()->mutable_style()->set_bvh(no_fingers);
  auto* hands = mixed.mutable_config()->mutable_options()->add_part_styles();
  hands->set_part(BODY_PART_HANDS);
  hands->mutable_style()->set_bvh(with_fingers);
  outcome = RunStream(*stub_, Chunked(mixed, S16(Tone(1.0)), 3200));
  ExpectContiguous(outcome, 30);
  EXPECT_EQ(parts_of(outcome), (std::vector<int>{BODY_PART_UPPER, BODY_PART_HANDS, BODY_PART_LOWER}));

  outcome = RunStream(*stub_, Chunked(Config(), S16(Tone(1.0)), 3200));
  ExpectContiguous(outcome, 30);
  EXPECT_TRUE(parts_of(outcome).empty()) << "no reference: the speaker's own style";

  struct Case {
    std::string name;
    std::function<void(persona::v1::GenerationOptions*)> set;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"broken BVH", [](auto* o) { o->mutable_style()->set_bvh("HIERARCHY\nROOT Hips\n{\nOFFSET 0 nope"); },
       "style.bvh:4: expected a finite number"},
      {"rig without arms",
       [&](auto* o) { o->mutable_style()->set_bvh(absl::StrReplaceAll(no_fingers, {{"ForeArm", "Elbow"}})); },
       "style.bvh: cannot map SMPL-X joints left_elbow"},
      {"hands from a rig without fingers",
       [&](auto* o) {
         auto* p = o->add_part_styles();
         p->set_part(BODY_PART_HANDS);
         p->mutable_style()->set_bvh(no_fingers);
       },
       "part_styles[0].style does not capture BODY_PART_HANDS"},
      {"face style",
       [&](auto* o) {
         auto* p = o->add_part_styles();
         p->set_part(persona::v1::BODY_PART_FACE);
         p->mutable_style()->set_bvh(no_fingers);
       },
       "part_styles[0].part is BODY_PART_FACE"},
      {"a part twice",
       [&](auto* o) {
         for (int i = 0; i < 2; ++i) {
           auto* p = o->add_part_styles();
           p->set_part(BODY_PART_LOWER);
           p->mutable_style()->set_bvh(no_fingers);
         }
       },
       "part_styles[1].part BODY_PART_LOWER is listed twice"},
      {"empty part style", [](auto* o) { o->add_part_styles()->set_part(BODY_PART_UPPER); },
       "part_styles[0].style has no beat2_npz, clip or bvh"},
      {"too long", [](auto* o) { o->mutable_style()->set_bvh(testing::MinimalRigBvh(30 * 60 * 10, false)); },
       "Frames is 18000; allowed 1..14400"},
  };
  for (const Case& c : cases) {
    StreamGesturesRequest config = Config();
    c.set(config.mutable_config()->mutable_options());
    outcome = RunStream(*stub_, {config});
    EXPECT_EQ(outcome.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.name;
    EXPECT_THAT(outcome.status.error_message(), HasSubstr(c.message)) << c.name;
  }
}

TEST_F(ServerIntegrationTest, IdleStreamsEndWithDeadlineExceeded) {
  grpc::ClientContext context;
  auto stream = stub_->StreamGestures(&context);
  ASSERT_TRUE(stream->Write(Config()));
  StreamGesturesResponse response;
  ASSERT_TRUE(stream->Read(&response));
  EXPECT_TRUE(response.has_started());
  while (stream->Read(&response)) {
  }
  const grpc::Status status = stream->Finish();  // The server gave up after 2 s of silence.
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("idle_timeout_seconds"));
}

TEST_F(ServerIntegrationTest, EightConcurrentStreamsAllComplete) {
  std::vector<StreamOutcome> outcomes(8);
  std::vector<std::thread> threads;
  for (int s = 0; s < 8; ++s) {
    threads.emplace_back([&, s] {
      StreamGesturesRequest config = Config();
      config.mutable_config()->mutable_options()->set_seed(s);
      if (s % 2 == 1) config.mutable_config()->mutable_options()->set_profile(persona::v1::PROFILE_LOW_LATENCY);
      outcomes[s] = RunStream(*stub_, Chunked(config, S16(Tone(5.0 + s)), 3200));
    });
  }
  for (auto& thread : threads) thread.join();
  for (int s = 0; s < 8; ++s) {
    SCOPED_TRACE(s);
    ExpectContiguous(outcomes[s], static_cast<size_t>(30 * (5 + s)));
  }
}

TEST_F(ServerIntegrationTest, GenerateReturnsABeat2NpzForAWholeFile) {
  audio::AudioBuffer buffer{44100, 2, {}};
  for (float v : Tone(6.5, 44100)) {
    buffer.samples.push_back(v);
    buffer.samples.push_back(-v);
  }
  auto file = audio::EncodeAudio(buffer, audio::AudioFileFormat::kFlac);
  ASSERT_TRUE(file.ok()) << file.status();
  grpc::ClientContext context;
  auto stream = stub_->Generate(&context);
  persona::v1::GenerateConfig config;
  config.set_result_format(persona::v1::RESULT_FORMAT_BEAT2_NPZ);
  config.set_file_name("tone.flac");
  ASSERT_TRUE(UploadForGeneration(*stream, config, *file, 20000));
  std::string npz;
  persona::v1::GenerateResponse response;
  uint64_t frames = 0;
  while (stream->Read(&response)) {
    npz += response.npz_chunk();
    if (response.has_summary()) frames = response.summary().frames();
  }
  ASSERT_TRUE(stream->Finish().ok());
  auto clip = motion::ReadBeat2NpzBytes(npz, "result");
  ASSERT_TRUE(clip.ok()) << clip.status();
  EXPECT_EQ(clip->num_frames, 195);
  EXPECT_EQ(frames, 195u);
  EXPECT_FLOAT_EQ(clip->betas[0], 0.1f);
}

TEST_F(ServerIntegrationTest, AnNpzResultIsChargedToTheServersByteBudget) {
  // 30 s of mono 8 kHz FLAC: an upload within the suite's limits whose npz
  // arrays (900 frames x 1484 bytes, 1.3 MB) do not fit its 1 MiB budget.
  audio::AudioBuffer buffer{8000, 1, Tone(30.0, 8000)};
  auto file = audio::EncodeAudio(buffer, audio::AudioFileFormat::kFlac);
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_LT(file->size(), 512u << 10) << "the upload alone must fit";
  auto generate = [&](persona::v1::ResultFormat format, uint64_t* frames) {
    grpc::ClientContext context;
    auto stream = stub_->Generate(&context);
    persona::v1::GenerateConfig config;
    config.set_result_format(format);
    config.set_file_name("long.flac");
    EXPECT_TRUE(UploadForGeneration(*stream, config, *file, 64 << 10));
    persona::v1::GenerateResponse response;
    while (stream->Read(&response)) {
      if (response.has_summary()) *frames = response.summary().frames();
    }
    return stream->Finish();
  };
  uint64_t frames = 0;
  const grpc::Status npz = generate(persona::v1::RESULT_FORMAT_BEAT2_NPZ, &frames);
  EXPECT_EQ(npz.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << npz.error_message();
  EXPECT_THAT(npz.error_message(), HasSubstr("max_total_upload_bytes"));
  EXPECT_THAT(npz.error_message(), HasSubstr("RESULT_FORMAT_FRAMES"));
  const grpc::Status streamed = generate(persona::v1::RESULT_FORMAT_FRAMES, &frames);
  EXPECT_TRUE(streamed.ok()) << streamed.error_message();
  EXPECT_EQ(frames, 900u) << "frames are streamed, not held: the same file succeeds";
  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (app_->buffered_upload_bytes() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(10));
  EXPECT_EQ(app_->buffered_upload_bytes(), 0) << "the refused result gave its bytes back";
}

TEST_F(ServerIntegrationTest, GenerateRejectsAFileItCannotDecode) {
  grpc::ClientContext context;
  auto stream = stub_->Generate(&context);
  persona::v1::GenerateConfig config;
  config.set_file_name("garbage.wav");
  const std::string garbage = "RIFF....WAVEnot really";
  ASSERT_TRUE(UploadForGeneration(*stream, config, garbage, garbage.size()));
  persona::v1::GenerateResponse response;
  while (stream->Read(&response)) {
  }
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("garbage.wav"));
}

TEST_F(ServerIntegrationTest, ConcurrentUploadsShareTheServersUploadBudget) {
  const std::string file(640 << 10, '\0');  // Within max_upload_bytes; two are not within the 1 MiB total.
  persona::v1::GenerateConfig config;
  config.set_file_name("zeros.bin");
  persona::v1::GenerateResponse response;
  // A whole upload in one more call; its final status.
  auto upload_whole = [&]() {
    grpc::ClientContext context;
    auto stream = stub_->Generate(&context);
    UploadForGeneration(*stream, config, file, 64 << 10);
    while (stream->Read(&response)) {
    }
    return stream->Finish();
  };

  grpc::ClientContext first_context;
  auto first = stub_->Generate(&first_context);
  persona::v1::GenerateRequest request;
  *request.mutable_config() = config;
  ASSERT_TRUE(first->Write(request));
  for (size_t offset = 0; offset < file.size(); offset += 64 << 10) {
    persona::v1::GenerateRequest chunk;
    chunk.set_file_chunk(file.substr(offset, 64 << 10));
    ASSERT_TRUE(first->Write(chunk));
  }
  // The first upload is buffered (not yet half-closed) ...
  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (app_->buffered_upload_bytes() < static_cast<int64_t>(file.size()) && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  // Its buffer's capacity: grown by doubling, capped at max_upload_bytes.
  ASSERT_EQ(app_->buffered_upload_bytes(), 768 << 10);
  const grpc::Status second = upload_whole();  // ... so a second one does not fit.
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << second.error_message();
  EXPECT_THAT(second.error_message(), HasSubstr("max_total_upload_bytes"));
  first->WritesDone();
  while (first->Read(&response)) {
  }
  EXPECT_EQ(first->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT) << "zeros are no audio file";
  // Both streams give their bytes back as they end.
  while (app_->buffered_upload_bytes() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(10));
  EXPECT_EQ(app_->buffered_upload_bytes(), 0) << "ended uploads give their bytes back";
  const grpc::Status third = upload_whole();  // With the budget free again it gets as far as decoding.
  EXPECT_EQ(third.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << third.error_message();
  EXPECT_THAT(third.error_message(), HasSubstr("zeros.bin"));
}

TEST_F(ServerIntegrationTest, GenerateRejectsAResultFormatItDoesNotKnow) {
  grpc::ClientContext context;
  auto stream = stub_->Generate(&context);
  persona::v1::GenerateConfig config;
  config.set_file_name("tone.wav");
  config.set_result_format(static_cast<persona::v1::ResultFormat>(7));  // From a newer client, say.
  UploadForGeneration(*stream, config, "", 1);  // Refused at its config.
  persona::v1::GenerateResponse response;
  while (stream->Read(&response)) {
  }
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("config.result_format 7"));
}

TEST_F(ServerIntegrationTest, ModelInfoAndHealthDescribeTheServer) {
  grpc::ClientContext context;
  persona::v1::ModelInfo info;
  ASSERT_TRUE(stub_->GetModelInfo(&context, {}, &info).ok());
  EXPECT_EQ(info.model_config(), "small");
  ASSERT_EQ(info.speakers_size(), 1);
  EXPECT_EQ(info.speakers(0).id(), "2");
  ASSERT_EQ(info.profiles_size(), 3);
  EXPECT_EQ(info.profiles(0).locked_prefix_tokens(), 8u);
  EXPECT_EQ(info.profiles(0).body_delay_frames(), 0u);
  const persona::v1::ProfileInfo& live = info.profiles(2);
  EXPECT_EQ(live.profile(), persona::v1::PROFILE_LIVE);
  EXPECT_EQ(live.name(), "live");
  EXPECT_EQ(live.hop_frames(), 4u);
  EXPECT_EQ(live.locked_prefix_tokens(), 30u);
  EXPECT_EQ(live.decoding_steps(), 1u);
  EXPECT_EQ(live.body_delay_frames(), 16u);
  EXPECT_NEAR(live.algorithmic_latency_seconds(), 4 / 30.0, 1e-9);
  EXPECT_EQ(info.limits().max_chunk_bytes(), 64u << 10);
  auto health = grpc::health::v1::Health::NewStub(channel_);
  for (const char* service : {"", kReadinessService}) {
    grpc::ClientContext health_context;
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(service);
    grpc::health::v1::HealthCheckResponse response;
    ASSERT_TRUE(health->Check(&health_context, request, &response).ok()) << service;
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING) << service;
  }
}

TEST_F(ServerIntegrationTest, MetricsParseAndCountWhatHappened) {
  const auto before = ParseMetrics(HttpGet(app_->metrics_port(), "/metrics"));
  ExpectContiguous(RunStream(*stub_, Chunked(Config(), S16(Tone(4.0)), 3200)), 120);
  auto bad = RunStream(*stub_, {Config(96000)});  // Refused before a session opens.
  ASSERT_EQ(bad.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  const float nan = std::nanf("");
  auto nan_stream = RunStream(*stub_, {Config(16000, persona::v1::AUDIO_ENCODING_PCM_F32LE),
                                       Audio(std::string(reinterpret_cast<const char*>(&nan), 4))});
  ASSERT_EQ(nan_stream.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);  // A session that failed ...
  StreamGesturesRequest bad_words;
  persona::v1::WordTiming* word = bad_words.mutable_words()->add_words();
  word->set_word("backwards");
  word->set_start_seconds(2.0);
  word->set_end_seconds(1.0);
  auto words_stream = RunStream(*stub_, {Config(), Audio(S16(Tone(0.5))), bad_words});
  ASSERT_EQ(words_stream.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);  // ... and another.
  const std::string errors = "persona_rpc_errors_total{code=\"INVALID_ARGUMENT\",rpc=\"StreamGestures\"}";
  const std::string handled_ok = "persona_rpcs_total{code=\"OK\",rpc=\"StreamGestures\"}";
  const std::string handled_bad = "persona_rpcs_total{code=\"INVALID_ARGUMENT\",rpc=\"StreamGestures\"}";
  // Every session RPC x code series exists before its first count, at 0
  // unless an earlier test counted it.
  for (const std::string& series :
       {errors, handled_ok, handled_bad, std::string("persona_rpc_errors_total{code=\"DATA_LOSS\",rpc=\"Generate\"}"),
        std::string("persona_rpcs_total{code=\"UNAUTHENTICATED\",rpc=\"Generate\"}")}) {
    EXPECT_EQ(before.count(series), 1u) << series;
  }
  EXPECT_EQ(before.count("persona_rpc_errors_total{code=\"OK\",rpc=\"Generate\"}"), 0u) << "OK is no error";
  // OnDone, which counts the RPCs, may trail the client's view slightly,
  // and a scrape reads the series one after another: wait for every counter
  // the test reads, not only the last one OnDone bumps.
  const std::string failed = "persona_sessions_total{outcome=\"failed\"}";
  const std::string completed = "persona_sessions_total{outcome=\"completed\"}";
  std::map<std::string, double> after;
  for (int attempt = 0; attempt < 100; ++attempt) {
    after = ParseMetrics(HttpGet(app_->metrics_port(), "/metrics"));
    if (after[errors] > before.at(errors) + 2 && after[handled_ok] > before.at(handled_ok) &&
        after[failed] >= before.at(failed) + 2 && after[completed] >= before.at(completed) + 1) {
      break;
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
  auto delta = [&](const std::string& name) {
    const double a = after.count(name) ? after.at(name) : 0, b = before.count(name) ? before.at(name) : 0;
    return a - b;
  };
  EXPECT_EQ(delta("persona_frames_total"), 120);
  EXPECT_EQ(delta("persona_sessions_total{outcome=\"completed\"}"), 1);
  EXPECT_EQ(delta("persona_sessions_total{outcome=\"failed\"}"), 2) << "NaN, bad word times; the refused call opened none";
  EXPECT_EQ(delta("persona_sessions_total{outcome=\"cancelled\"}"), 0);
  // Streams are live traffic; Generate jobs (none here) would count as batch.
  // By profile too: the quality profile's lag is 30 times the live one's.
  EXPECT_EQ(delta("persona_first_frame_latency_seconds_count{profile=\"quality\",traffic=\"live\"}"), 1);
  EXPECT_EQ(delta("persona_audio_to_frame_lag_seconds_count{profile=\"quality\",traffic=\"live\"}"), 120);
  for (const char* profile : {"low_latency", "live"}) {
    const std::string series = absl::StrCat("persona_audio_to_frame_lag_seconds_count{profile=\"", profile,
                                            "\",traffic=\"live\"}");
    EXPECT_EQ(after.count(series), 1u) << series << " exists before its first frame";
    EXPECT_EQ(delta(series), 0);
  }
  EXPECT_EQ(delta("persona_audio_to_frame_lag_seconds_count{profile=\"quality\",traffic=\"batch\"}"), 0);
  EXPECT_NEAR(delta("persona_audio_seconds_total{traffic=\"live\"}"), 4.5, 1e-6)
      << "the good stream's 4 s and the bad words' 0.5 s";
  EXPECT_GT(delta("persona_session_compute_seconds_total{traffic=\"live\"}"), 0);
  EXPECT_GE(delta("persona_window_compute_seconds_count"), 1);
  EXPECT_EQ(delta("persona_batch_size_count"), delta("persona_window_compute_seconds_count"));
  EXPECT_EQ(delta(errors), 3);
  EXPECT_EQ(delta(handled_ok), 1);
  EXPECT_EQ(delta(handled_bad), 3);
  EXPECT_EQ(after["persona_sessions_max"], 16);
  EXPECT_EQ(after.count("persona_build_info{device=\"cpu\",model=\"persona-small-random\",precision=\"fp32\",version=\"0.1.0\"}"), 1u);
}

}  // namespace
}  // namespace persona::server
