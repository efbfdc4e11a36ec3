// End-to-end checks of the persona-server executable itself: start-up log,
// health, and the SIGTERM drain that still delivers every owed frame.
#include <signal.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "core/audio/audio_file.h"
#include "core/motion/motion_clip.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/http_get.h"
#include "tests/testing/random_model.h"
#include "tests/testing/subprocess.h"

namespace persona {
namespace {

using ::testing::HasSubstr;

// Extracts the integer value of `key=` from a logfmt line.
int FieldInt(const std::string& line, const std::string& key) {
  const size_t at = line.find(" " + key + "=");
  if (at == std::string::npos) return -1;
  const size_t begin = at + key.size() + 2;
  const size_t end = line.find(' ', begin);
  int value = -1;
  if (!absl::SimpleAtoi(line.substr(begin, end - begin), &value)) return -1;
  return value;
}

class ServerBinaryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    model_dir_ = dir_ + "/model";
    ASSERT_TRUE(testing::WriteRandomModelDirectory(testing::SmallTestConfig(), 5, model_dir_).ok());
  }
  // Starts the server and returns its first log line.
  std::string StartServer(std::unique_ptr<testing::Subprocess>* server, std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {testing::BinaryDir() + "/persona-server", "--port=0", "--metrics_port=0",
                                     "--listen_address=127.0.0.1", "--model=" + model_dir_};
    argv.insert(argv.end(), extra.begin(), extra.end());
    *server = std::make_unique<testing::Subprocess>(argv);
    auto first = (*server)->ReadStderrLine(absl::Seconds(120));
    return first.value_or("");
  }
  std::string dir_, model_dir_;
};

TEST_F(ServerBinaryTest, LogsPortsVersionBlasThreadsThenExitsCleanlyOnSigterm) {
  std::unique_ptr<testing::Subprocess> server;
  const std::string first = StartServer(&server);
  EXPECT_THAT(first, HasSubstr("persona-server listening"));
  const int grpc_port = FieldInt(first, "grpc_port");
  EXPECT_GT(grpc_port, 0) << first;
  EXPECT_GT(FieldInt(first, "metrics_port"), 0) << first;
  EXPECT_THAT(first, HasSubstr("version="));
  EXPECT_THAT(first, HasSubstr("blas="));
  EXPECT_GT(FieldInt(first, "torch_threads"), 0) << first;

  const testing::CommandResult health = testing::RunCommand(
      {testing::BinaryDir() + "/persona-client", "health", absl::StrCat("--server=127.0.0.1:", grpc_port)},
      absl::Seconds(30));
  EXPECT_EQ(health.exit_code, 0) << health.stderr_text;
  EXPECT_THAT(health.stdout_text, HasSubstr("SERVING"));

  server->Signal(SIGTERM);
  auto code = server->Wait(absl::Seconds(60));
  ASSERT_TRUE(code.has_value()) << "server did not exit after SIGTERM";
  EXPECT_EQ(*code, 0);
}

// Runs persona-server with `flag`, expecting it to refuse to start with an
// error that contains `cause`.
void ExpectRefusesToStart(const std::string& flag, const std::string& cause) {
  testing::Subprocess server({testing::BinaryDir() + "/persona-server", "--port=0", "--metrics_port=-1", flag});
  auto code = server.Wait(absl::Seconds(120));
  ASSERT_TRUE(code.has_value()) << flag;
  EXPECT_NE(*code, 0) << flag;
  bool named = false;
  for (const std::string& line : server.stderr_lines()) named = named || line.find(cause) != std::string::npos;
  while (auto line = server.ReadStderrLine(absl::Milliseconds(100))) named = named || line->find(cause) != std::string::npos;
  EXPECT_TRUE(named) << flag << ": the error should name " << cause;
}

// --listen_address=:: is dual-stack for gRPC and metrics alike.
TEST_F(ServerBinaryTest, ListensOnIpv6AndIpv4AtOnce) {
  std::unique_ptr<testing::Subprocess> server;
  const std::string first = StartServer(&server, {"--listen_address=::"});
  const int grpc_port = FieldInt(first, "grpc_port"), metrics_port = FieldInt(first, "metrics_port");
  ASSERT_GT(grpc_port, 0) << first;
  ASSERT_GT(metrics_port, 0) << first;
  for (const std::string& host : {absl::StrCat("[::1]:", grpc_port), absl::StrCat("127.0.0.1:", grpc_port)}) {
    const testing::CommandResult health = testing::RunCommand(
        {testing::BinaryDir() + "/persona-client", "health", "--server=" + host}, absl::Seconds(30));
    EXPECT_EQ(health.exit_code, 0) << host << ": " << health.stderr_text;
    EXPECT_THAT(health.stdout_text, HasSubstr("SERVING")) << host;
  }
  for (const std::string address : {"::1", "127.0.0.1"}) {
    absl::StatusOr<std::string> scrape = testing::HttpGet(address, metrics_port, "/metrics");
    ASSERT_TRUE(scrape.ok()) << address << ": " << scrape.status();
    EXPECT_THAT(*scrape, HasSubstr("persona_build_info")) << address;
  }
  server->Signal(SIGTERM);
  EXPECT_TRUE(server->Wait(absl::Seconds(60)).has_value());
}

TEST_F(ServerBinaryTest, RefusesToStartWithABadModelDirectory) {
  ExpectRefusesToStart("--model=" + dir_ + "/missing", "missing");
}

TEST_F(ServerBinaryTest, RefusesAChunkBoundPastWhatGrpcCanReceive) {
  // Twice the bound is gRPC's receive limit, an int: 2 GiB would overflow it.
  ExpectRefusesToStart("--max_chunk_bytes=2147483648", "max_chunk_bytes");
}

TEST_F(ServerBinaryTest, RefusesAStyleLimitPastWhatTheModelEncodes) {
  ExpectRefusesToStart("--max_style_frames=4000", "max_style_frames must be in [4, 3600]");
}

TEST_F(ServerBinaryTest, RefusesAQueueBoundBelowTheSessionLimit) {
  // Default --max_sessions is 64: a 32-window queue could fail running streams.
  ExpectRefusesToStart("--max_queued_windows=32", "--max_queued_windows (32) must be at least --max_sessions (64)");
}

TEST_F(ServerBinaryTest, SigtermMidStreamStillDeliversEveryOwedFrame) {
  // Six seconds of speech-like tone, streamed at real-time pace.
  audio::AudioBuffer audio{16000, 1, {}};
  for (int i = 0; i < 6 * 16000; ++i) {
    const double t = i / 16000.0;
    audio.samples.push_back(static_cast<float>(0.2 * std::sin(2 * M_PI * 3 * t) * std::sin(2 * M_PI * 200 * t)));
  }
  const std::string wav = dir_ + "/speech.wav";
  ASSERT_TRUE(audio::WriteAudioFile(wav, audio, audio::AudioFileFormat::kWavPcm16).ok());

  std::unique_ptr<testing::Subprocess> server;
  const std::string first = StartServer(&server, {"--drain_deadline_seconds=60"});
  const int grpc_port = FieldInt(first, "grpc_port");
  ASSERT_GT(grpc_port, 0) << first;
  const std::string out = dir_ + "/out.npz";
  testing::Subprocess client({testing::BinaryDir() + "/persona-client", "stream",
                              absl::StrCat("--server=127.0.0.1:", grpc_port), "--audio=" + wav, "--out=" + out});
  absl::SleepFor(absl::Seconds(2));
  server->Signal(SIGTERM);  // Mid-stream: four seconds of audio still to come.
  // While it drains the port stays open: readiness answers NOT_SERVING and a
  // new stream is refused UNAVAILABLE 'draining' (not "connection refused").
  absl::SleepFor(absl::Milliseconds(300));
  const testing::CommandResult readiness = testing::RunCommand(
      {testing::BinaryDir() + "/persona-client", "health", absl::StrCat("--server=127.0.0.1:", grpc_port),
       "--service=persona.v1.GestureService"},
      absl::Seconds(30));
  EXPECT_THAT(readiness.stdout_text, HasSubstr("NOT_SERVING")) << readiness.stderr_text;
  const testing::CommandResult refused = testing::RunCommand(
      {testing::BinaryDir() + "/persona-client", "stream", absl::StrCat("--server=127.0.0.1:", grpc_port),
       "--audio=" + wav, "--out=" + dir_ + "/refused.npz", "--as_fast_as_possible"},
      absl::Seconds(30));
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_THAT(refused.stderr_text, HasSubstr("UNAVAILABLE")) << refused.stderr_text;
  EXPECT_THAT(refused.stderr_text, HasSubstr("draining")) << refused.stderr_text;
  auto client_code = client.Wait(absl::Seconds(120));
  ASSERT_TRUE(client_code.has_value());
  std::string client_log;
  while (auto line = client.ReadStderrLine(absl::Milliseconds(100))) client_log += *line + "\n";
  for (const auto& line : client.stderr_lines()) client_log += line + "\n";
  EXPECT_EQ(*client_code, 0) << client_log;
  auto clip = motion::ReadBeat2Npz(out);
  ASSERT_TRUE(clip.ok()) << clip.status();
  EXPECT_EQ(clip->num_frames, 180) << "every owed frame arrives despite the drain";
  auto server_code = server->Wait(absl::Seconds(60));
  ASSERT_TRUE(server_code.has_value());
  EXPECT_EQ(*server_code, 0);
}

// After the drain /metrics answers --metrics_linger_seconds more, showing
// the drain, then the process exits cleanly.
TEST_F(ServerBinaryTest, MetricsLingerAfterTheDrainForTheFinalScrape) {
  std::unique_ptr<testing::Subprocess> server;
  const std::string first = StartServer(&server, {"--metrics_linger_seconds=5"});
  const int metrics_port = FieldInt(first, "metrics_port");
  ASSERT_GT(metrics_port, 0) << first;
  server->Signal(SIGTERM);
  bool lingering = false;
  while (auto line = server->ReadStderrLine(absl::Seconds(30))) {
    if (line->find("metrics linger") != std::string::npos) {
      lingering = true;
      break;
    }
  }
  ASSERT_TRUE(lingering) << "no linger after the drain";
  absl::StatusOr<std::string> scrape = testing::HttpGet("127.0.0.1", metrics_port, "/metrics");
  ASSERT_TRUE(scrape.ok()) << scrape.status();
  EXPECT_THAT(*scrape, HasSubstr("persona_draining 1"));
  auto code = server->Wait(absl::Seconds(60));
  ASSERT_TRUE(code.has_value()) << "the server did not exit after its linger";
  EXPECT_EQ(*code, 0);
}

// A stream still running at the drain deadline ends UNAVAILABLE (gRPC's
// shutdown), as docs/api.md says; the client keeps the frames it got.
TEST_F(ServerBinaryTest, AStreamPastTheDrainDeadlineEndsUnavailable) {
  audio::AudioBuffer audio{16000, 1, std::vector<float>(8 * 16000, 0.1f)};
  const std::string wav = dir_ + "/long.wav";
  ASSERT_TRUE(audio::WriteAudioFile(wav, audio, audio::AudioFileFormat::kWavPcm16).ok());
  std::unique_ptr<testing::Subprocess> server;
  const int grpc_port = FieldInt(StartServer(&server, {"--drain_deadline_seconds=1"}), "grpc_port");
  ASSERT_GT(grpc_port, 0);
  testing::Subprocess client({testing::BinaryDir() + "/persona-client", "stream",
                              absl::StrCat("--server=127.0.0.1:", grpc_port), "--audio=" + wav,
                              "--out=" + dir_ + "/cut.npz"});
  absl::SleepFor(absl::Seconds(1));
  server->Signal(SIGTERM);  // Seven seconds of real-time audio left, one of drain.
  auto client_code = client.Wait(absl::Seconds(60));
  ASSERT_TRUE(client_code.has_value());
  EXPECT_NE(*client_code, 0);
  std::string client_log;
  while (auto line = client.ReadStderrLine(absl::Milliseconds(100))) client_log += *line + "\n";
  for (const auto& line : client.stderr_lines()) client_log += line + "\n";
  EXPECT_THAT(client_log, HasSubstr("stream failed: UNAVAILABLE")) << client_log;
  auto server_code = server->Wait(absl::Seconds(60));
  ASSERT_TRUE(server_code.has_value());
  EXPECT_EQ(*server_code, 0);
}

}  // namespace
}  // namespace persona
