// Flow control on the RPC edge: a slow reader and a small audio buffer slow
// a stream down but never fail or hang it.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <thread>

#include "absl/time/clock.h"
#include "core/audio/audio_file.h"
#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/server_app.h"
#include "tests/server/generate_upload.h"
#include "tests/testing/fake_gesture_model.h"

namespace persona::server {
namespace {

std::vector<float> Speech(double seconds, int rate) {
  std::vector<float> samples(static_cast<size_t>(seconds * rate));
  for (size_t i = 0; i < samples.size(); ++i) {
    const double t = static_cast<double>(i) / rate;
    samples[i] = static_cast<float>(0.2 * std::sin(2 * M_PI * 3 * t) * std::sin(2 * M_PI * 200 * t));
  }
  return samples;
}

std::unique_ptr<ServerApp> StartServer(const ServerOptions& overrides) {
  ServerOptions options = overrides;
  options.listen_address = "127.0.0.1";
  options.port = 0;
  options.metrics_port = -1;
  auto app = ServerApp::Start(options, std::make_unique<testing::FakeGestureModel>());
  EXPECT_TRUE(app.ok()) << app.status();
  return app.ok() ? *std::move(app) : nullptr;
}

std::unique_ptr<persona::v1::GestureService::Stub> Stub(const ServerApp& app) {
  return persona::v1::GestureService::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(app.grpc_port()), grpc::InsecureChannelCredentials()));
}

using ClientStream =
    grpc::ClientReaderWriter<persona::v1::StreamGesturesRequest, persona::v1::StreamGesturesResponse>;

// Sends `samples` (f32le) in chunks of `chunk_samples`, then EndOfAudio and
// half-closes. Stops early if the stream breaks.
void SendAudioAndEnd(ClientStream& stream, const std::vector<float>& samples, size_t chunk_samples) {
  for (size_t offset = 0; offset < samples.size(); offset += chunk_samples) {
    persona::v1::StreamGesturesRequest chunk;
    chunk.mutable_audio()->set_data(std::string(reinterpret_cast<const char*>(samples.data() + offset),
                                                std::min(chunk_samples, samples.size() - offset) * 4));
    if (!stream.Write(chunk)) return;
  }
  persona::v1::StreamGesturesRequest end;
  end.mutable_end_of_audio();
  stream.Write(end);
  stream.WritesDone();
}

// Opens a Generate call asking for frames (2-minute deadline) and uploads
// `samples` at `rate_hz` as a FLAC file; null if that failed.
std::unique_ptr<GenerateStream> StartFramesGenerate(persona::v1::GestureService::Stub& stub,
                                                    grpc::ClientContext& context, std::vector<float> samples,
                                                    int rate_hz) {
  auto file = audio::EncodeAudio(audio::AudioBuffer{rate_hz, 1, std::move(samples)}, audio::AudioFileFormat::kFlac);
  if (!file.ok()) return nullptr;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(2));
  auto stream = stub.Generate(&context);
  persona::v1::GenerateConfig config;
  config.set_result_format(persona::v1::RESULT_FORMAT_FRAMES);
  if (!UploadForGeneration(*stream, config, *file, 100000)) return nullptr;
  return stream;
}

// A client that stops reading for longer than the idle timeout while the
// server holds its output is slowed down (the server stops reading its
// audio), not failed with DEADLINE_EXCEEDED.
TEST(FlowControlTest, ASlowReaderIsNotIdle) {
  ServerOptions options;
  options.idle_timeout_seconds = 1;
  options.max_pending_responses = 1;
  auto app = StartServer(options);
  ASSERT_NE(app, nullptr);
  auto stub = Stub(*app);
  grpc::ClientContext context;
  auto stream = stub->StreamGestures(&context);
  persona::v1::StreamGesturesRequest request;
  request.mutable_config()->mutable_audio()->set_sample_rate_hz(16000);
  request.mutable_config()->mutable_audio()->set_encoding(persona::v1::AUDIO_ENCODING_PCM_F32LE);
  request.mutable_config()->mutable_options()->set_profile(persona::v1::PROFILE_LOW_LATENCY);
  ASSERT_TRUE(stream->Write(request));
  const std::vector<float> audio = Speech(20.0, 16000);
  std::thread writer([&] { SendAudioAndEnd(*stream, audio, 1600); });
  absl::SleepFor(absl::Seconds(3));  // Not reading: the server's output backs up.
  persona::v1::StreamGesturesResponse response;
  uint64_t frames = 0;
  while (stream->Read(&response)) frames += response.frames().frames_size();
  writer.join();
  const grpc::Status status = stream->Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(frames, 600u);
}

// A client that sends its audio and then never reads would hold its session
// (and a max_sessions slot) for ever: HTTP/2 flow control blocks the
// server's write. After stalled_reader_timeout_seconds the server cancels it
// and the slot is free again.
TEST(FlowControlTest, AClientThatNeverReadsIsCancelledAndItsSlotFreed) {
  ServerOptions options;
  options.stalled_reader_timeout_seconds = 1;
  options.max_sessions = 1;
  auto app = StartServer(options);
  ASSERT_NE(app, nullptr);
  auto stub = Stub(*app);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(2));
  auto stream = stub->StreamGestures(&context);
  persona::v1::StreamGesturesRequest request;
  request.mutable_config()->mutable_audio()->set_sample_rate_hz(16000);
  request.mutable_config()->mutable_audio()->set_encoding(persona::v1::AUDIO_ENCODING_PCM_F32LE);
  ASSERT_TRUE(stream->Write(request));
  // Ten minutes of audio: far more output (about 20 MB of frames) than the
  // HTTP/2 windows hold.
  const std::vector<float> audio = Speech(600.0, 16000);
  std::thread writer([&] { SendAudioAndEnd(*stream, audio, 16000); });

  // The slot frees without this client doing anything: a second session
  // (max_sessions = 1) is eventually admitted and completes.
  persona::v1::StreamGesturesResponse second_first;
  grpc::Status second_status;
  const absl::Time give_up = absl::Now() + absl::Seconds(60);
  do {
    absl::SleepFor(absl::Milliseconds(500));
    grpc::ClientContext second_context;
    auto second = stub->StreamGestures(&second_context);
    ASSERT_TRUE(second->Write(request));
    SendAudioAndEnd(*second, std::vector<float>(audio.begin(), audio.begin() + 16000), 16000);
    while (second->Read(&second_first)) {
    }
    second_status = second->Finish();
  } while (second_status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED && absl::Now() < give_up);
  EXPECT_TRUE(second_status.ok()) << second_status.error_message();

  // The stalled client finds its stream ended early, not with every frame.
  persona::v1::StreamGesturesResponse response;
  uint64_t frames = 0;
  while (stream->Read(&response)) frames += response.frames().frames_size();
  writer.join();
  const grpc::Status status = stream->Finish();
  EXPECT_FALSE(status.ok());
  EXPECT_LT(frames, 18000u);
}

// With the smallest allowed audio buffer, a long Generate upload still
// completes: a paused session always resumes.
TEST(FlowControlTest, GenerateCompletesWithTheSmallestAudioBuffer) {
  ServerOptions options;
  options.max_buffered_audio_seconds = 10;
  auto app = StartServer(options);
  ASSERT_NE(app, nullptr);
  auto stub = Stub(*app);
  grpc::ClientContext context;
  auto stream = StartFramesGenerate(*stub, context, Speech(45.0, 22050), 22050);
  ASSERT_NE(stream, nullptr);
  persona::v1::GenerateResponse response;
  uint64_t frames = 0, last = 0;
  bool contiguous = true;
  while (stream->Read(&response)) {
    for (const auto& frame : response.frames().frames()) {
      contiguous = contiguous && frame.index() == frames;
      last = frame.index();
      ++frames;
    }
  }
  const grpc::Status status = stream->Finish();
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(frames, 1350u);
  EXPECT_EQ(last, 1349u);
  EXPECT_TRUE(contiguous);
}

// A Generate client that stops reading makes the job wait for output room
// (woken by write completions, not polling); cancelling wakes it, the job
// ends, and the server stops cleanly with nothing left running.
TEST(FlowControlTest, AGenerateJobWaitingForTheReaderEndsWhenTheClientCancels) {
  ServerOptions options;
  options.max_pending_responses = 2;
  auto app = StartServer(options);
  ASSERT_NE(app, nullptr);
  auto stub = Stub(*app);
  grpc::ClientContext context;
  auto stream = StartFramesGenerate(*stub, context, Speech(60.0, 16000), 16000);
  ASSERT_NE(stream, nullptr);
  persona::v1::GenerateResponse response;
  int frame_messages = 0;
  while (frame_messages < 3 && stream->Read(&response)) frame_messages += response.has_frames();
  ASSERT_EQ(frame_messages, 3) << "the job should have started sending";
  absl::SleepFor(absl::Milliseconds(500));  // The job fills the output bound and waits.
  context.TryCancel();
  while (stream->Read(&response)) {
  }
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  app.reset();  // Joins the job thread: hangs here if the wait never woke.
}

// The length check happens on the header, before decoding.
TEST(FlowControlTest, GenerateRefusesAFileLongerThanTheStreamLimit) {
  ServerOptions options;
  options.max_stream_audio_seconds = 5;
  auto app = StartServer(options);
  ASSERT_NE(app, nullptr);
  auto stub = Stub(*app);
  auto file = audio::EncodeAudio(audio::AudioBuffer{16000, 1, Speech(6.0, 16000)}, audio::AudioFileFormat::kWavPcm16);
  ASSERT_TRUE(file.ok());
  grpc::ClientContext context;
  auto stream = stub->Generate(&context);
  persona::v1::GenerateConfig config;
  config.set_file_name("six_seconds.wav");
  ASSERT_TRUE(UploadForGeneration(*stream, config, *file, file->size()));
  persona::v1::GenerateResponse response;
  while (stream->Read(&response)) {
  }
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::OUT_OF_RANGE) << status.error_message();
  EXPECT_THAT(status.error_message(), ::testing::HasSubstr("max_stream_audio_seconds"));
}

}  // namespace
}  // namespace persona::server
