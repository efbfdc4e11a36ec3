// ServerApp: persona-server's composition root. It loads the model, builds
// the engine, the gRPC server (GestureService, health, reflection, TLS) and
// the /metrics endpoint, runs the housekeeping thread (idle timeouts,
// readiness, the real-time-factor gauge) and implements the SIGTERM drain.
// Start() and DrainAndStop() are called from one thread (main or a test);
// the accessors are thread-safe.
#ifndef PERSONA_SERVER_SERVER_APP_H_
#define PERSONA_SERVER_SERVER_APP_H_

#include <memory>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "core/engine/engine.h"
#include "core/model/gesture_model.h"
#include "server/metrics.h"
#include "server/metrics_http_server.h"
#include "server/server_options.h"
#include "server/session_stream.h"
#include "server/work_queue.h"

namespace grpc {
class Server;
}  // namespace grpc
namespace prometheus {
class Registry;
}  // namespace prometheus

namespace persona::server {

class GestureService;
class ResumeTokens;

// The health-check service name that reports readiness (liveness is "").
inline constexpr char kReadinessService[] = "persona.v1.GestureService";

class ServerApp {
 public:
  // Loads the model named by `options` (model_dir, or the embedded default)
  // and starts serving. Logs one line with the bound gRPC and metrics
  // ports, version, BLAS and thread counts before anything else.
  static absl::StatusOr<std::unique_ptr<ServerApp>> Start(const ServerOptions& options);
  // The same with a given model (tests, benchmarks).
  static absl::StatusOr<std::unique_ptr<ServerApp>> Start(const ServerOptions& options,
                                                          std::unique_ptr<model::GestureModel> model);

  ServerApp(const ServerApp&) = delete;
  ServerApp& operator=(const ServerApp&) = delete;
  ~ServerApp();  // DrainAndStop() with no drain time if still running.

  int grpc_port() const { return grpc_port_; }
  int metrics_port() const { return metrics_port_; }
  engine::Engine& engine() { return *engine_; }
  // Bytes Generate's upload buffers and npz results hold right now (the
  // buffers' capacity, the results' arrays; bounded by
  // max_total_upload_bytes).
  int64_t buffered_upload_bytes() const { return upload_budget_.used_bytes(); }

  // Readiness turns NOT_SERVING, new sessions are refused (the port stays
  // open), in-flight streams get drain_deadline_seconds to finish (then are
  // cancelled), /metrics answers metrics_linger_seconds more, and the server
  // stops. Idempotent.
  void DrainAndStop();

 private:
  explicit ServerApp(const ServerOptions& options);
  void Housekeeping();

  ServerOptions options_;
  std::shared_ptr<prometheus::Registry> registry_;
  std::unique_ptr<ServerMetrics> metrics_;
  std::unique_ptr<MetricsHttpServer> metrics_server_;
  // Before the engine: a stream the engine's last session still holds
  // unregisters from it when it goes.
  ResumableStreams resumable_streams_;
  std::unique_ptr<engine::Engine> engine_;
  StreamRegistry streams_;
  JobThreads jobs_;
  ByteBudget upload_budget_;
  // One thread imports style references (parse, retarget, check) off the
  // callback threads; stopped after the RPCs, before the engine.
  std::unique_ptr<BoundedWorkQueue> style_imports_;
  std::unique_ptr<ResumeTokens> resume_tokens_;  // Null with resume_window_seconds 0.
  ServiceContext context_;
  std::unique_ptr<GestureService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::thread housekeeping_;
  absl::Notification stop_housekeeping_;
  // Serialises readiness updates, so a housekeeping tick computed before a
  // drain cannot report SERVING after the drain reported NOT_SERVING.
  absl::Mutex readiness_mu_;
  int grpc_port_ = 0;
  int metrics_port_ = -1;
};

// Loads the model `options` name: model_dir, or the embedded default.
absl::StatusOr<std::unique_ptr<model::GestureModel>> LoadServerModel(const ServerOptions& options);

}  // namespace persona::server

#endif  // PERSONA_SERVER_SERVER_APP_H_
