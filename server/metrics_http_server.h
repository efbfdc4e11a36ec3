// MetricsHttpServer: serves a prometheus::Registry as text on GET /metrics.
//
// Why not prometheus::Exposer: Debian's civetweb starts its threads with a
// 100 KiB stack, and once libtorch is loaded its static TLS no longer fits,
// so pthread_create fails with EINVAL ("null context when constructing
// CivetServer"). This is a deliberately small HTTP/1.1 responder: one thread
// polling every open connection (so a slow or silent peer never holds up a
// scrape), one request per connection, a bounded request size, a deadline
// for each whole exchange and a bounded number of open connections (the
// oldest is dropped for a newcomer). IPv4 and IPv6; "::" is dual-stack.
// Start/Stop from one thread; serving runs on its own thread.
#ifndef PERSONA_SERVER_METRICS_HTTP_SERVER_H_
#define PERSONA_SERVER_METRICS_HTTP_SERVER_H_

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace persona::server {

struct MetricsHttpOptions {
  // From accept to the last response byte; a peer slower than this is cut.
  absl::Duration exchange_deadline = absl::Seconds(5);
  int max_connections = 32;  // Open at once; the oldest is closed for a new one.
};

class MetricsHttpServer {
 public:
  // Binds `address:port` (an IPv4 or IPv6 literal; port 0 picks a free one)
  // and starts serving.
  static absl::StatusOr<std::unique_ptr<MetricsHttpServer>> Start(const std::string& address, int port,
                                                                  std::shared_ptr<prometheus::Registry> registry,
                                                                  const MetricsHttpOptions& options = {});

  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;
  ~MetricsHttpServer();  // Stops serving.

  int port() const { return port_; }

 private:
  struct Connection;

  MetricsHttpServer(int listen_fd, int port, std::shared_ptr<prometheus::Registry> registry,
                    const MetricsHttpOptions& options);
  void Serve();
  // Reads what `connection` sent; once its request is complete, queues the
  // response. False when the connection is done with (closed by the peer,
  // malformed, or answered in full).
  bool OnReadable(Connection& connection);
  bool OnWritable(Connection& connection);
  std::string Respond(const std::string& request) const;

  int listen_fd_;
  int port_;
  int stop_pipe_[2] = {-1, -1};
  std::shared_ptr<prometheus::Registry> registry_;
  MetricsHttpOptions options_;
  std::thread thread_;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_METRICS_HTTP_SERVER_H_
