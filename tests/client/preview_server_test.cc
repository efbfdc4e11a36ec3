// PreviewServer over raw sockets: what it serves, the WebSocket handshake and
// frames byte for byte (RFC 6455), and its bounds. The page itself runs in a
// real Chromium in tests/client/preview_browser_test.mjs.
#include "client/preview_server.h"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/preview_assets.h"
#include "core/motion/smplx_layout.h"
#include "tests/testing/http_get.h"

namespace persona::client {
namespace {

#define PERSONA_REQUIRE_PREVIEW()                                                              \
  if (!HasPreviewAssets()) {                                                                   \
    GTEST_SKIP() << "built without the browser preview (scripts/install_web_deps.sh)";         \
  }

std::unique_ptr<PreviewServer> StartServer(const PreviewServerOptions& options = {}) {
  auto server = PreviewServer::Start("127.0.0.1", 0, "talk.wav", 30.0, options);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? *std::move(server) : nullptr;
}

// Opens a WebSocket to /frames as the page would (Host and Origin this
// server; `host`/`origin` override them); returns the socket and the reply.
int OpenViewer(int port, std::string* reply, std::string host = "", std::string origin = "") {
  absl::StatusOr<int> fd = testing::ConnectTcp("127.0.0.1", port);
  EXPECT_TRUE(fd.ok()) << fd.status();
  if (!fd.ok()) return -1;
  if (host.empty()) host = absl::StrCat("127.0.0.1:", port);
  if (origin.empty()) origin = absl::StrCat("http://", host);
  // The key and its accept value are RFC 6455's own example (section 1.3).
  EXPECT_TRUE(testing::SendBytes(*fd, absl::StrCat("GET /frames HTTP/1.1\r\nHost: ", host, "\r\nOrigin: ", origin,
                                                   "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                                                   "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                                                   "Sec-WebSocket-Version: 13\r\n\r\n"))
                  .ok());
  reply->clear();
  char c;
  while (reply->find("\r\n\r\n") == std::string::npos && recv(*fd, &c, 1, 0) == 1) reply->push_back(c);
  return *fd;
}

// Reads exactly `n` bytes (or fewer at close or timeout).
std::string ReadBytes(int fd, size_t n) {
  std::string bytes;
  char buffer[4096];
  while (bytes.size() < n) {
    const ssize_t got = recv(fd, buffer, std::min(sizeof(buffer), n - bytes.size()), 0);
    if (got <= 0) break;
    bytes.append(buffer, static_cast<size_t>(got));
  }
  return bytes;
}

TEST(PreviewServerTest, ServesThePageItsScriptAndTheLiveMotionDescription) {
  PERSONA_REQUIRE_PREVIEW();
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto page = testing::HttpGet("127.0.0.1", server->port(), "/");
  ASSERT_TRUE(page.ok()) << page.status();
  EXPECT_NE(page->find("HTTP/1.1 200"), std::string::npos) << *page;
  EXPECT_NE(page->find("<canvas id=\"view\">"), std::string::npos);
  EXPECT_NE(page->find("talk.wav (live)"), std::string::npos);
  auto script = testing::HttpGet("127.0.0.1", server->port(), "/preview.js");
  ASSERT_TRUE(script.ok());
  EXPECT_NE(script->find(std::string(PreviewScript().substr(0, 200))), std::string::npos);
  auto motion = testing::HttpGet("127.0.0.1", server->port(), "/motion.js?x=1");
  ASSERT_TRUE(motion.ok());
  EXPECT_NE(motion->find("\"live\":\"same-origin\""), std::string::npos) << *motion;
  auto missing = testing::HttpGet("127.0.0.1", server->port(), "/etc/passwd");
  ASSERT_TRUE(missing.ok());
  EXPECT_NE(missing->find("HTTP/1.1 404"), std::string::npos);
  auto not_upgraded = testing::HttpGet("127.0.0.1", server->port(), "/frames");
  ASSERT_TRUE(not_upgraded.ok());
  EXPECT_NE(not_upgraded->find("HTTP/1.1 426"), std::string::npos);
}

TEST(PreviewServerTest, AViewerGetsEachFrameFromWhenItJoinedThenAClose) {
  PERSONA_REQUIRE_PREVIEW();
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  std::vector<float> positions(3 * motion::kNumJoints);
  server->Publish(0, positions.data());  // Before anyone watches: nobody gets it.
  std::string reply;
  const int fd = OpenViewer(server->port(), &reply);
  ASSERT_GE(fd, 0);
  EXPECT_NE(reply.find("HTTP/1.1 101"), std::string::npos) << reply;
  EXPECT_NE(reply.find("Sec-WebSocket-Accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo="), std::string::npos) << reply;
  for (int i = 0; i < 200 && server->viewers() == 0; ++i) absl::SleepFor(absl::Milliseconds(10));
  ASSERT_EQ(server->viewers(), 1);
  for (uint64_t index : {7u, 8u}) {
    for (size_t k = 0; k < positions.size(); ++k) positions[k] = static_cast<float>(index) + 0.001f * k;
    server->Publish(index, positions.data());
  }
  server->Finish();
  const size_t payload = 4 + 4 * positions.size();  // 664 bytes: a 16-bit length.
  for (uint32_t expected : {7u, 8u}) {
    const std::string frame = ReadBytes(fd, 4 + payload);
    ASSERT_EQ(frame.size(), 4 + payload);
    EXPECT_EQ(static_cast<uint8_t>(frame[0]), 0x82) << "FIN, binary";
    EXPECT_EQ(static_cast<uint8_t>(frame[1]), 126) << "unmasked, 16-bit length";
    EXPECT_EQ((static_cast<uint8_t>(frame[2]) << 8) | static_cast<uint8_t>(frame[3]), static_cast<int>(payload));
    uint32_t index;
    std::memcpy(&index, frame.data() + 4, 4);
    EXPECT_EQ(index, expected);
    float last;
    std::memcpy(&last, frame.data() + frame.size() - 4, 4);
    EXPECT_FLOAT_EQ(last, static_cast<float>(expected) + 0.001f * (positions.size() - 1));
  }
  const std::string close_frame = ReadBytes(fd, 4);
  ASSERT_EQ(close_frame.size(), 4u);
  EXPECT_EQ(static_cast<uint8_t>(close_frame[0]), 0x88) << "close";
  close(fd);
}

TEST(PreviewServerTest, ViewersBeyondTheLimitAreTurnedAwayAndASlowOneIsDropped) {
  PERSONA_REQUIRE_PREVIEW();
  PreviewServerOptions options;
  options.max_viewers = 1;
  options.max_backlog_bytes = 16 << 10;
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  std::string reply;
  const int first = OpenViewer(server->port(), &reply);
  EXPECT_NE(reply.find("HTTP/1.1 101"), std::string::npos) << reply;
  const int second = OpenViewer(server->port(), &reply);
  EXPECT_NE(reply.find("HTTP/1.1 503"), std::string::npos) << reply;
  close(second);
  ASSERT_EQ(server->viewers(), 1);
  // The first viewer never reads: once the socket buffers are full its
  // backlog grows past the bound and it is let go, not buffered forever.
  std::vector<float> positions(3 * motion::kNumJoints, 1.0f);
  uint64_t published = 0;
  for (; published < 40000 && server->viewers() > 0; ++published) {
    server->Publish(published, positions.data());
    if (published % 50 == 49) absl::SleepFor(absl::Milliseconds(2));
  }
  EXPECT_GT(published, 100u) << "dropped before its socket could have filled";
  for (int i = 0; i < 500 && server->viewers() > 0; ++i) absl::SleepFor(absl::Milliseconds(10));
  EXPECT_EQ(server->viewers(), 0);
  close(first);
  // A new viewer is welcome again, and one that keeps reading is never
  // dropped, however many frames pass.
  const int third = OpenViewer(server->port(), &reply);
  EXPECT_NE(reply.find("HTTP/1.1 101"), std::string::npos) << reply;
  for (int i = 0; i < 200 && server->viewers() == 0; ++i) absl::SleepFor(absl::Milliseconds(10));
  constexpr int kFrames = 3000;
  const size_t frame_bytes = 4 + 4 + 4 * positions.size();
  std::thread reader([&] {
    const std::string all = ReadBytes(third, kFrames * frame_bytes);
    EXPECT_EQ(all.size(), kFrames * frame_bytes);
  });
  for (int index = 0; index < kFrames; ++index) {
    server->Publish(index, positions.data());
    if (index % 50 == 49) absl::SleepFor(absl::Milliseconds(2));
  }
  reader.join();
  EXPECT_EQ(server->viewers(), 1);
  close(third);
}

TEST(PreviewServerTest, OnlyThePreviewPageItselfMayWatch) {
  PERSONA_REQUIRE_PREVIEW();
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  std::string reply;
  // Another site's page (browsers let it open WebSockets anywhere).
  close(OpenViewer(server->port(), &reply, "", "https://elsewhere.example"));
  EXPECT_NE(reply.find("HTTP/1.1 403"), std::string::npos) << reply;
  // A name an attacker's DNS could point at this address.
  const std::string rebound = absl::StrCat("elsewhere.example:", server->port());
  close(OpenViewer(server->port(), &reply, rebound, "http://" + rebound));
  EXPECT_NE(reply.find("HTTP/1.1 403"), std::string::npos) << reply;
  const std::string local = absl::StrCat("localhost:", server->port());
  const int viewer = OpenViewer(server->port(), &reply, local, "http://" + local);
  EXPECT_NE(reply.find("HTTP/1.1 101"), std::string::npos) << reply;
  close(viewer);
}

TEST(PreviewServerTest, AViewerJoiningAfterTheEndGetsAClose) {
  PERSONA_REQUIRE_PREVIEW();
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  server->Finish();
  absl::SleepFor(absl::Milliseconds(50));
  std::string reply;
  const int fd = OpenViewer(server->port(), &reply);
  EXPECT_NE(reply.find("HTTP/1.1 101"), std::string::npos) << reply;
  const std::string close_frame = ReadBytes(fd, 4);
  ASSERT_EQ(close_frame.size(), 4u);
  EXPECT_EQ(static_cast<uint8_t>(close_frame[0]), 0x88) << "close";
  close(fd);
}

TEST(PreviewServerTest, ABadAddressIsNamed) {
  PERSONA_REQUIRE_PREVIEW();
  auto server = PreviewServer::Start("localhost", 0, "x", 30.0);
  ASSERT_FALSE(server.ok());
  EXPECT_NE(server.status().message().find("'localhost'"), std::string::npos) << server.status();
}

}  // namespace
}  // namespace persona::client
