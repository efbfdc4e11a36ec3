#include "client/preview_server.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <openssl/evp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "client/preview.h"
#include "client/preview_assets.h"
#include "core/motion/smplx_layout.h"
#include "core/util/tcp_listener.h"

namespace persona::client {
namespace {

constexpr size_t kMaxRequestBytes = 8192;
constexpr size_t kMaxInboundFrameBytes = 64 << 10;
constexpr absl::Duration kRequestDeadline = absl::Seconds(5);
constexpr char kWebSocketGuid[] = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";  // RFC 6455, 1.3.

// Sec-WebSocket-Accept for a client's Sec-WebSocket-Key (RFC 6455, 4.2.2).
std::string WebSocketAccept(absl::string_view key) {
  const std::string joined = absl::StrCat(key, kWebSocketGuid);
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(joined.data(), joined.size(), digest, &length, EVP_sha1(), nullptr);
  return absl::Base64Escape(absl::string_view(reinterpret_cast<const char*>(digest), length));
}

// An unmasked server-to-client WebSocket frame (RFC 6455, 5.2).
std::string WebSocketFrame(uint8_t opcode, absl::string_view payload) {
  std::string frame(1, static_cast<char>(0x80 | opcode));  // FIN + opcode.
  const size_t length = payload.size();
  if (length < 126) {
    frame.push_back(static_cast<char>(length));
  } else if (length < 65536) {
    frame += {static_cast<char>(126), static_cast<char>(length >> 8), static_cast<char>(length & 0xff)};
  } else {
    frame.push_back(static_cast<char>(127));
    for (int shift = 56; shift >= 0; shift -= 8) frame.push_back(static_cast<char>((length >> shift) & 0xff));
  }
  frame.append(payload.data(), payload.size());
  return frame;
}

const std::string& CloseFrame() {
  static const std::string* frame = new std::string(WebSocketFrame(0x8, std::string("\x03\xe8", 2)));  // 1000.
  return *frame;
}

// The value of header `name` (lower case) in an HTTP request, or "".
std::string HeaderValue(const std::string& request, absl::string_view name) {
  for (absl::string_view line : absl::StrSplit(request, "\r\n")) {
    const size_t colon = line.find(':');
    if (colon == absl::string_view::npos) continue;
    if (absl::AsciiStrToLower(absl::StripAsciiWhitespace(line.substr(0, colon))) == name) {
      return std::string(absl::StripAsciiWhitespace(line.substr(colon + 1)));
    }
  }
  return "";
}

// True for "localhost", an IPv4 literal or a bracketed IPv6 literal, with
// an optional port.
bool IsLocalOrLiteralHost(absl::string_view host) {
  if (absl::StartsWith(host, "[")) {
    const size_t end = host.find(']');
    if (end == absl::string_view::npos) return false;
    in6_addr v6;
    return inet_pton(AF_INET6, std::string(host.substr(1, end - 1)).c_str(), &v6) == 1;
  }
  const std::string name(host.substr(0, host.find(':')));
  in_addr v4;
  return absl::EqualsIgnoreCase(name, "localhost") || inet_pton(AF_INET, name.c_str(), &v4) == 1;
}

}  // namespace

struct PreviewServer::Connection {
  int fd = -1;
  absl::Time deadline;      // For a plain request and a closing viewer; open viewers have none.
  bool read_closed = false; // The peer sent EOF; what is queued still goes out.
  std::string request;      // Until it is complete.
  std::string out;          // Bytes to send.
  size_t sent = 0;
  bool viewer = false;      // Upgraded to the WebSocket.
  bool close_after_send = false;
  bool closing = false;     // A viewer past its close frame, on its deadline.
  std::string inbound;      // A viewer's frames to us (only close and ping matter).

  size_t backlog() const { return out.size() - sent; }
};

absl::StatusOr<std::unique_ptr<PreviewServer>> PreviewServer::Start(const std::string& address, int port,
                                                                    const std::string& title, double frame_rate_hz,
                                                                    const PreviewServerOptions& options) {
  if (absl::Status built = CheckPreviewBuilt(); !built.ok()) return built;
  if (options.max_viewers < 1 || options.max_connections < options.max_viewers + 1) {
    return absl::InvalidArgumentError("preview: max_connections must exceed max_viewers >= 1");
  }
  absl::StatusOr<TcpListener> listener = ListenTcp(address, port, "preview");
  if (!listener.ok()) return listener.status();
  std::unique_ptr<PreviewServer> server(
      new PreviewServer(listener->fd, listener->port, title, frame_rate_hz, options));
  if (pipe2(server->wake_pipe_, O_CLOEXEC | O_NONBLOCK) != 0) {
    return absl::InternalError(absl::StrCat("pipe2: ", strerror(errno)));
  }
  server->thread_ = std::thread([raw = server.get()] { raw->Serve(); });
  return server;
}

PreviewServer::PreviewServer(int listen_fd, int port, const std::string& title, double frame_rate_hz,
                             const PreviewServerOptions& options)
    : listen_fd_(listen_fd),
      port_(port),
      page_(PreviewPage(absl::StrCat(title, " (live)"))),
      motion_script_(PreviewMotionScript({}, frame_rate_hz, "", "same-origin")),
      options_(options) {}

PreviewServer::~PreviewServer() {
  if (thread_.joinable()) {
    {
      absl::MutexLock lock(&mu_);
      stopping_ = true;
    }
    Wake();
    thread_.join();
  }
  close(listen_fd_);
  for (int fd : wake_pipe_) {
    if (fd >= 0) close(fd);
  }
}

void PreviewServer::Wake() {
  const char byte = 0;
  [[maybe_unused]] const ssize_t ignored = write(wake_pipe_[1], &byte, 1);  // A full pipe is awake already.
}

void PreviewServer::Publish(uint64_t index, const float* joint_positions) {
  std::string payload(4 + 3 * motion::kNumJoints * sizeof(float), '\0');
  const uint32_t index32 = static_cast<uint32_t>(index);
  std::memcpy(payload.data(), &index32, 4);  // Little-endian, as the page reads it.
  std::memcpy(payload.data() + 4, joint_positions, 3 * motion::kNumJoints * sizeof(float));
  {
    absl::MutexLock lock(&mu_);
    if (finished_ || stopping_) return;
    published_.push_back(WebSocketFrame(0x2, payload));
  }
  Wake();
}

void PreviewServer::Finish() {
  {
    absl::MutexLock lock(&mu_);
    finished_ = true;
  }
  Wake();
}

int PreviewServer::viewers() const {
  absl::MutexLock lock(&mu_);
  return viewers_;
}

void PreviewServer::Serve() {
  std::vector<Connection> open;  // In accept order: the front is the oldest.
  std::vector<pollfd> fds;
  bool finish_sent = false;
  while (true) {
    fds.assign({{listen_fd_, POLLIN, 0}, {wake_pipe_[0], POLLIN, 0}});
    absl::Time next_deadline = absl::InfiniteFuture();
    for (const Connection& c : open) {
      fds.push_back({c.fd, static_cast<short>((c.read_closed ? 0 : POLLIN) | (c.backlog() > 0 ? POLLOUT : 0)), 0});
      if (!c.viewer || c.close_after_send) next_deadline = std::min(next_deadline, c.deadline);
    }
    const int timeout_ms = next_deadline == absl::InfiniteFuture()
                               ? -1
                               : static_cast<int>(std::clamp<int64_t>(
                                     absl::ToInt64Milliseconds(next_deadline - absl::Now()) + 1, 0, 60000));
    if (poll(fds.data(), fds.size(), timeout_ms) < 0 && errno != EINTR) {
      absl::MutexLock lock(&mu_);
      stopping_ = true;  // Publish stops queueing for a thread that is gone.
      break;
    }

    std::vector<std::string> messages;
    bool finished = false;
    if (fds[1].revents != 0) {
      char drain[256];
      while (read(wake_pipe_[0], drain, sizeof(drain)) > 0) {
      }
      absl::MutexLock lock(&mu_);
      if (stopping_) break;
      messages.swap(published_);
      finished = finished_;
    }
    const absl::Time now = absl::Now();
    std::vector<Connection> still_open;
    for (size_t i = 0; i < open.size(); ++i) {
      Connection& c = open[i];
      bool keep = (c.viewer && !c.close_after_send) || now < c.deadline;
      const short events = fds[i + 2].revents;
      if (keep && (events & POLLIN)) keep = OnReadable(c);
      const bool was_open_viewer = c.viewer && !c.close_after_send;
      if (keep && was_open_viewer) {
        for (const std::string& message : messages) c.out += message;
        // After the last frame every viewer, a late one too, gets a close.
        if (finished || finish_sent) {
          c.out += CloseFrame();
          c.close_after_send = true;
        }
      }
      // A closing viewer gets a few seconds to take its last bytes.
      if (keep && c.viewer && c.close_after_send && !c.closing) {
        c.closing = true;
        c.deadline = now + kRequestDeadline;
      }
      if (keep && c.backlog() > 0) keep = OnWritable(c);
      // A viewer this far behind (what its socket would not take) would only
      // see the past: let it go.
      if (keep && was_open_viewer) keep = c.backlog() <= options_.max_backlog_bytes;
      if (keep && (events & (POLLERR | POLLHUP)) && c.backlog() == 0) keep = false;
      if (keep) {
        still_open.push_back(std::move(c));
      } else {
        close(c.fd);
      }
    }
    finish_sent = finish_sent || finished;
    open = std::move(still_open);
    if (fds[0].revents & POLLIN) {
      while (true) {
        const int fd = accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
        if (fd < 0) {
          // Out of descriptors: the listener stays readable; do not spin.
          if (errno == EMFILE || errno == ENFILE) absl::SleepFor(absl::Milliseconds(50));
          break;
        }
        if (static_cast<int>(open.size()) >= options_.max_connections) {
          // Make room by dropping the oldest plain request or closing
          // viewer; open viewers stay.
          auto oldest = std::find_if(open.begin(), open.end(),
                                     [](const Connection& c) { return !c.viewer || c.close_after_send; });
          if (oldest == open.end()) {
            close(fd);
            continue;
          }
          close(oldest->fd);
          open.erase(oldest);
        }
        Connection c;
        c.fd = fd;
        c.deadline = absl::Now() + kRequestDeadline;
        open.push_back(std::move(c));
      }
    }
    const int viewers = static_cast<int>(std::count_if(open.begin(), open.end(), [](const Connection& c) {
      return c.viewer && !c.close_after_send;
    }));
    absl::MutexLock lock(&mu_);
    viewers_ = viewers;
  }
  for (const Connection& c : open) close(c.fd);
}

bool PreviewServer::OnReadable(Connection& c) {
  char buffer[4096];
  while (true) {
    const ssize_t n = recv(c.fd, buffer, sizeof(buffer), 0);
    if (n == 0) {
      // Half-closed: an answered request still gets its answer.
      c.read_closed = true;
      return c.backlog() > 0;
    }
    if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    if (!c.viewer) {
      if (!c.out.empty()) continue;  // Answered already; ignore what follows.
      c.request.append(buffer, static_cast<size_t>(n));
      if (c.request.find("\r\n\r\n") != std::string::npos) {
        c.out = Respond(c.request, c);
        c.close_after_send = !c.viewer;
      } else if (c.request.size() > kMaxRequestBytes) {
        c.out = HttpResponse(431, "Request Header Fields Too Large", "text/plain", "too large\n");
        c.close_after_send = true;
      }
      continue;
    }
    c.inbound.append(buffer, static_cast<size_t>(n));
    // Whole frames from the page (RFC 6455, 5.2: masked, any length).
    while (c.inbound.size() >= 2) {
      const uint8_t opcode = static_cast<uint8_t>(c.inbound[0]) & 0x0f;
      const bool masked = (static_cast<uint8_t>(c.inbound[1]) & 0x80) != 0;
      uint64_t length = static_cast<uint8_t>(c.inbound[1]) & 0x7f;
      size_t header = 2;
      if (length >= 126) {
        const size_t extra = length == 126 ? 2 : 8;
        if (c.inbound.size() < 2 + extra) break;
        length = 0;
        for (size_t k = 0; k < extra; ++k) length = (length << 8) | static_cast<uint8_t>(c.inbound[2 + k]);
        header += extra;
      }
      // Browsers mask every frame (RFC 6455, 5.1), and control frames are
      // at most 125 bytes (5.5); anything else is not our page.
      if (!masked || length > kMaxInboundFrameBytes || (opcode >= 0x8 && length > 125)) return false;
      const size_t mask_at = header;
      header += masked ? 4 : 0;
      if (c.inbound.size() < header + length) break;
      std::string payload = c.inbound.substr(header, length);
      for (size_t k = 0; masked && k < payload.size(); ++k) payload[k] ^= c.inbound[mask_at + k % 4];
      c.inbound.erase(0, header + length);
      if (opcode == 0x8) {  // Close: answer it and go.
        if (!c.close_after_send) c.out += CloseFrame();
        c.close_after_send = true;
      } else if (opcode == 0x9 && !c.close_after_send) {  // Ping.
        c.out += WebSocketFrame(0xA, payload);
      }
    }
    if (c.inbound.size() > kMaxInboundFrameBytes + 16) return false;
  }
}

bool PreviewServer::OnWritable(Connection& c) {
  while (c.sent < c.out.size()) {
    const ssize_t n = send(c.fd, c.out.data() + c.sent, c.out.size() - c.sent, MSG_NOSIGNAL);
    if (n < 0) {
      // What went out is dropped from the buffer, so it holds the backlog
      // only, even for a viewer that never quite catches up.
      if (c.sent > (64 << 10)) {
        c.out.erase(0, c.sent);
        c.sent = 0;
      }
      return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    }
    c.sent += static_cast<size_t>(n);
  }
  c.out.clear();
  c.sent = 0;
  return !c.close_after_send;
}

std::string PreviewServer::Respond(const std::string& request, Connection& c) {
  const std::string request_line = request.substr(0, request.find("\r\n"));
  if (!absl::StartsWith(request_line, "GET ")) {
    return HttpResponse(405, "Method Not Allowed", "text/plain", "only GET\n");
  }
  const size_t path_end = request_line.find(' ', 4);
  std::string path = request_line.substr(4, path_end - 4);
  path = path.substr(0, path.find('?'));
  if (path == "/" || path == "/index.html") return HttpResponse(200, "OK", "text/html; charset=utf-8", page_);
  if (path == "/preview.js") return HttpResponse(200, "OK", "text/javascript; charset=utf-8", PreviewScript());
  if (path == "/motion.js") return HttpResponse(200, "OK", "text/javascript; charset=utf-8", motion_script_);
  if (path == "/favicon.ico") return HttpResponse(204, "No Content", "image/x-icon", "");
  if (path == "/frames") {
    const std::string key = HeaderValue(request, "sec-websocket-key");
    if (key.empty() || !absl::EqualsIgnoreCase(HeaderValue(request, "upgrade"), "websocket")) {
      return HttpResponse(426, "Upgrade Required", "text/plain", "/frames is a WebSocket\n");
    }
    // Browsers let any page open a WebSocket anywhere: only the page this
    // server served (same origin), reached by IP or localhost (not a name
    // an attacker's DNS could point here), may watch.
    const std::string host = HeaderValue(request, "host"), origin = HeaderValue(request, "origin");
    if (!IsLocalOrLiteralHost(host) || (!origin.empty() && origin != absl::StrCat("http://", host))) {
      return HttpResponse(403, "Forbidden", "text/plain", "only the preview page itself may watch\n");
    }
    {
      absl::MutexLock lock(&mu_);
      if (viewers_ >= options_.max_viewers) {
        return HttpResponse(503, "Service Unavailable", "text/plain", "too many viewers\n");
      }
      ++viewers_;  // Counted until the serving loop recounts.
    }
    c.viewer = true;
    return absl::StrCat("HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n",
                        "Sec-WebSocket-Accept: ", WebSocketAccept(key), "\r\n\r\n");
  }
  return HttpResponse(404, "Not Found", "text/plain", "not found\n");
}

}  // namespace persona::client
