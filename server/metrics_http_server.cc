#include "server/metrics_http_server.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <sstream>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

namespace persona::server {
namespace {

constexpr size_t kMaxRequestBytes = 8192;

std::string Response(int code, const char* reason, const std::string& content_type, const std::string& body) {
  return absl::StrCat("HTTP/1.1 ", code, " ", reason, "\r\nContent-Type: ", content_type,
                      "\r\nContent-Length: ", body.size(), "\r\nConnection: close\r\n\r\n", body);
}

// The socket address of an IPv4 or IPv6 literal.
absl::StatusOr<sockaddr_storage> ParseAddress(const std::string& address, int port, socklen_t* length) {
  sockaddr_storage storage{};
  auto* v4 = reinterpret_cast<sockaddr_in*>(&storage);
  if (inet_pton(AF_INET, address.c_str(), &v4->sin_addr) == 1) {
    v4->sin_family = AF_INET;
    v4->sin_port = htons(static_cast<uint16_t>(port));
    *length = sizeof(sockaddr_in);
    return storage;
  }
  storage = {};
  auto* v6 = reinterpret_cast<sockaddr_in6*>(&storage);
  if (inet_pton(AF_INET6, address.c_str(), &v6->sin6_addr) == 1) {
    v6->sin6_family = AF_INET6;
    v6->sin6_port = htons(static_cast<uint16_t>(port));
    *length = sizeof(sockaddr_in6);
    return storage;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("metrics listen address '", address, "' is not an IPv4 or IPv6 address"));
}

}  // namespace

struct MetricsHttpServer::Connection {
  int fd = -1;
  absl::Time deadline;
  std::string request;
  std::string response;  // Empty while reading.
  size_t sent = 0;
};

absl::StatusOr<std::unique_ptr<MetricsHttpServer>> MetricsHttpServer::Start(
    const std::string& address, int port, std::shared_ptr<prometheus::Registry> registry,
    const MetricsHttpOptions& options) {
  if (options.max_connections < 1 || options.exchange_deadline <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("metrics server: max_connections and exchange_deadline must be positive");
  }
  socklen_t length = 0;
  absl::StatusOr<sockaddr_storage> addr = ParseAddress(address, port, &length);
  if (!addr.ok()) return addr.status();
  const int fd = socket(addr->ss_family, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) return absl::InternalError(absl::StrCat("socket: ", strerror(errno)));
  const int one = 1, zero = 0;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  // "::" takes IPv4 clients too (dual stack), whatever the host's default.
  if (addr->ss_family == AF_INET6) setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &zero, sizeof(zero));
  if (bind(fd, reinterpret_cast<const sockaddr*>(&*addr), length) != 0 || listen(fd, 64) != 0) {
    const std::string error = strerror(errno);
    close(fd);
    return absl::UnavailableError(absl::StrCat("cannot bind metrics port ", address, ":", port, ": ", error));
  }
  sockaddr_storage bound{};
  socklen_t bound_length = sizeof(bound);
  getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &bound_length);
  const int bound_port = bound.ss_family == AF_INET6 ? ntohs(reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port)
                                                     : ntohs(reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
  std::unique_ptr<MetricsHttpServer> server(new MetricsHttpServer(fd, bound_port, std::move(registry), options));
  if (pipe2(server->stop_pipe_, O_CLOEXEC) != 0) {
    return absl::InternalError(absl::StrCat("pipe2: ", strerror(errno)));
  }
  server->thread_ = std::thread([raw = server.get()] { raw->Serve(); });
  return server;
}

MetricsHttpServer::MetricsHttpServer(int listen_fd, int port, std::shared_ptr<prometheus::Registry> registry,
                                     const MetricsHttpOptions& options)
    : listen_fd_(listen_fd), port_(port), registry_(std::move(registry)), options_(options) {}

MetricsHttpServer::~MetricsHttpServer() {
  if (thread_.joinable()) {
    const char byte = 0;
    [[maybe_unused]] const ssize_t ignored = write(stop_pipe_[1], &byte, 1);
    thread_.join();
  }
  close(listen_fd_);
  for (int fd : stop_pipe_) {
    if (fd >= 0) close(fd);
  }
}

void MetricsHttpServer::Serve() {
  std::vector<Connection> open;  // In accept order: the front is the oldest.
  std::vector<pollfd> fds;
  while (true) {
    fds.assign({{listen_fd_, POLLIN, 0}, {stop_pipe_[0], POLLIN, 0}});
    absl::Time next_deadline = absl::InfiniteFuture();
    for (const Connection& c : open) {
      fds.push_back({c.fd, static_cast<short>(c.response.empty() ? POLLIN : POLLOUT), 0});
      next_deadline = std::min(next_deadline, c.deadline);
    }
    const int timeout_ms = open.empty() ? -1
                                        : static_cast<int>(std::clamp<int64_t>(
                                              absl::ToInt64Milliseconds(next_deadline - absl::Now()) + 1, 0, 60000));
    if (poll(fds.data(), fds.size(), timeout_ms) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    if (fds[1].revents != 0) break;
    const absl::Time now = absl::Now();
    std::vector<Connection> still_open;
    for (size_t i = 0; i < open.size(); ++i) {
      Connection& c = open[i];
      const short events = fds[i + 2].revents;
      bool keep = now < c.deadline;
      if (keep && events != 0) keep = c.response.empty() ? OnReadable(c) : OnWritable(c);
      if (keep) {
        still_open.push_back(std::move(c));
      } else {
        close(c.fd);
      }
    }
    open = std::move(still_open);
    if ((fds[0].revents & POLLIN) == 0) continue;
    while (true) {
      const int fd = accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
      if (fd < 0) break;
      if (static_cast<int>(open.size()) >= options_.max_connections) {
        close(open.front().fd);
        open.erase(open.begin());
      }
      Connection c;
      c.fd = fd;
      c.deadline = absl::Now() + options_.exchange_deadline;
      open.push_back(std::move(c));
    }
  }
  for (const Connection& c : open) close(c.fd);
}

bool MetricsHttpServer::OnReadable(Connection& c) {
  char buffer[2048];
  while (true) {
    const ssize_t n = recv(c.fd, buffer, sizeof(buffer), 0);
    if (n == 0) return false;
    if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    c.request.append(buffer, static_cast<size_t>(n));
    if (c.request.find("\r\n\r\n") != std::string::npos) {
      c.response = Respond(c.request);
      return OnWritable(c);
    }
    if (c.request.size() > kMaxRequestBytes) {
      c.response = Response(431, "Request Header Fields Too Large", "text/plain", "too large\n");
      return OnWritable(c);
    }
  }
}

bool MetricsHttpServer::OnWritable(Connection& c) {
  while (c.sent < c.response.size()) {
    const ssize_t n = send(c.fd, c.response.data() + c.sent, c.response.size() - c.sent, MSG_NOSIGNAL);
    if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    c.sent += static_cast<size_t>(n);
  }
  return false;  // Answered in full: close.
}

std::string MetricsHttpServer::Respond(const std::string& request) const {
  const std::string request_line = request.substr(0, request.find("\r\n"));
  if (!absl::StartsWith(request_line, "GET ")) return Response(405, "Method Not Allowed", "text/plain", "only GET\n");
  const size_t path_end = request_line.find(' ', 4);
  const std::string path = request_line.substr(4, path_end - 4);
  if (path == "/metrics" || absl::StartsWith(path, "/metrics?")) {
    std::ostringstream body;
    prometheus::TextSerializer().Serialize(body, registry_->Collect());
    return Response(200, "OK", "text/plain; version=0.0.4; charset=utf-8", body.str());
  }
  return Response(404, "Not Found", "text/plain", "see /metrics\n");
}

}  // namespace persona::server
