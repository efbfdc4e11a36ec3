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
#include "core/util/tcp_listener.h"

namespace persona::server {
namespace {

constexpr size_t kMaxRequestBytes = 8192;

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
  absl::StatusOr<TcpListener> listener = ListenTcp(address, port, "metrics");
  if (!listener.ok()) return listener.status();
  const int fd = listener->fd, bound_port = listener->port;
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
      c.response = HttpResponse(431, "Request Header Fields Too Large", "text/plain", "too large\n");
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
  if (!absl::StartsWith(request_line, "GET ")) {
    return HttpResponse(405, "Method Not Allowed", "text/plain", "only GET\n");
  }
  const size_t path_end = request_line.find(' ', 4);
  const std::string path = request_line.substr(4, path_end - 4);
  if (path == "/metrics" || absl::StartsWith(path, "/metrics?")) {
    std::ostringstream body;
    prometheus::TextSerializer().Serialize(body, registry_->Collect());
    return HttpResponse(200, "OK", "text/plain; version=0.0.4; charset=utf-8", body.str());
  }
  return HttpResponse(404, "Not Found", "text/plain", "see /metrics\n");
}

}  // namespace persona::server
