#include "server/server_app.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <prometheus/registry.h>

#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/model/torch_runtime.h"
#include "core/util/blas_info.h"
#include "core/util/log.h"
#include "core/util/status_macros.h"
#include "core/util/version.h"
#include "server/metrics_http_server.h"

namespace persona::server {

ServerApp::ServerApp(const ServerOptions& options) : options_(options) {}

ServerApp::~ServerApp() {
  if (server_ != nullptr) server_->Shutdown(std::chrono::system_clock::now());
}

absl::StatusOr<std::unique_ptr<ServerApp>> ServerApp::Start(const ServerOptions& options) {
  std::unique_ptr<ServerApp> app(new ServerApp(options));
  PERSONA_RETURN_IF_ERROR(model::ConfigureTorchRuntime(options.torch_threads));

  app->registry_ = std::make_shared<prometheus::Registry>();
  if (options.metrics_port >= 0) {
    PERSONA_ASSIGN_OR_RETURN(app->metrics_server_,
                             MetricsHttpServer::Start(options.listen_address,
                                                      options.metrics_port, app->registry_));
    app->metrics_port_ = app->metrics_server_->port();
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(absl::StrCat(options.listen_address, ":", options.port),
                           grpc::InsecureServerCredentials(), &app->grpc_port_);
  app->server_ = builder.BuildAndStart();
  if (app->server_ == nullptr || app->grpc_port_ == 0) {
    return absl::UnavailableError(absl::StrCat("cannot bind gRPC port ", options.port));
  }

  const BlasInfo blas = DetectBlas();
  const model::TorchRuntimeInfo torch = model::GetTorchRuntimeInfo();
  PERSONA_LOG(Info) << "persona-server listening" << LogField("grpc_port", app->grpc_port_)
                    << LogField("metrics_port", app->metrics_port_)
                    << LogField("version", Version()) << LogField("blas", blas.vendor)
                    << LogField("blas_threads", blas.threads)
                    << LogField("torch_threads", torch.intra_op_threads)
                    << LogField("cpu_capability", torch.cpu_capability)
                    << LogField("device", options.device);
  if (!blas.optimized) {
    PERSONA_LOG(Warning) << "running on an unoptimised BLAS; model inference will be about "
                            "30x slower. Install libopenblas0-pthread."
                         << LogField("blas_library", blas.library_path);
  } else {
    PERSONA_LOG(Info) << "BLAS" << LogField("library", blas.library_path)
                      << LogField("config", blas.config);
  }
  return app;
}

void ServerApp::DrainAndStop() {
  if (server_ == nullptr) return;
  server_->GetHealthCheckService()->SetServingStatus(false);
  const auto deadline =
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(options_.drain_deadline_seconds * 1000));
  server_->Shutdown(deadline);
  server_->Wait();
  server_.reset();
}

}  // namespace persona::server
