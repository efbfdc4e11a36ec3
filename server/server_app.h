// ServerApp: persona-server's composition root. It owns the gRPC server, the
// health and reflection services and the Prometheus exposer, and implements
// the SIGTERM drain. Start() and DrainAndStop() are called from main(); the
// accessors are thread-safe.
#ifndef PERSONA_SERVER_SERVER_APP_H_
#define PERSONA_SERVER_SERVER_APP_H_

#include <memory>

#include "absl/status/statusor.h"
#include "server/metrics_http_server.h"
#include "server/server_options.h"

namespace grpc {
class Server;
}  // namespace grpc
namespace prometheus {
class Registry;
}  // namespace prometheus

namespace persona::server {

class ServerApp {
 public:
  // Binds the ports and starts serving. Logs one line with the bound gRPC and
  // metrics ports, version, BLAS and thread counts before anything else.
  static absl::StatusOr<std::unique_ptr<ServerApp>> Start(const ServerOptions& options);

  ServerApp(const ServerApp&) = delete;
  ServerApp& operator=(const ServerApp&) = delete;
  ~ServerApp();

  int grpc_port() const { return grpc_port_; }
  int metrics_port() const { return metrics_port_; }

  // Health turns NOT_SERVING, new sessions are refused, in-flight streams get
  // drain_deadline_seconds to finish, then the server stops.
  void DrainAndStop();

 private:
  explicit ServerApp(const ServerOptions& options);

  ServerOptions options_;
  std::shared_ptr<prometheus::Registry> registry_;
  std::unique_ptr<MetricsHttpServer> metrics_server_;
  std::unique_ptr<grpc::Server> server_;
  int grpc_port_ = 0;
  int metrics_port_ = -1;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_SERVER_APP_H_
