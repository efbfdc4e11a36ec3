// MetricsHttpServer: serves a prometheus::Registry as text on GET /metrics.
//
// Why not prometheus::Exposer: Debian's civetweb starts its threads with a
// 100 KiB stack, and once libtorch is loaded its static TLS no longer fits,
// so pthread_create fails with EINVAL ("null context when constructing
// CivetServer"). This is a deliberately small HTTP/1.1 responder: one thread,
// one request per connection, bounded request size and socket timeouts.
// Start/Stop from one thread; serving runs on its own thread.
#ifndef PERSONA_SERVER_METRICS_HTTP_SERVER_H_
#define PERSONA_SERVER_METRICS_HTTP_SERVER_H_

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace persona::server {

class MetricsHttpServer {
 public:
  // Binds `address:port` (port 0 picks a free one) and starts serving.
  static absl::StatusOr<std::unique_ptr<MetricsHttpServer>> Start(
      const std::string& address, int port, std::shared_ptr<prometheus::Registry> registry);

  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;
  ~MetricsHttpServer();  // Stops serving.

  int port() const { return port_; }

 private:
  MetricsHttpServer(int listen_fd, int port, std::shared_ptr<prometheus::Registry> registry);
  void Serve();
  void HandleConnection(int fd);

  int listen_fd_;
  int port_;
  int stop_pipe_[2] = {-1, -1};
  std::shared_ptr<prometheus::Registry> registry_;
  std::thread thread_;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_METRICS_HTTP_SERVER_H_
