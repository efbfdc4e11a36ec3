#include "server/server_app.h"

#include <malloc.h>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>
#include <prometheus/registry.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/model/torch_gesture_model.h"
#include "core/model/torch_runtime.h"
#include "core/util/blas_info.h"
#include "core/util/file_io.h"
#include "core/util/log.h"
#include "core/util/status_macros.h"
#include "core/util/tcp_listener.h"
#include "core/util/version.h"
#include "proto/grpc/health/v1/health.pb.h"
#include "server/embedded_model.h"
#include "server/gesture_service.h"
#include "server/resume_token.h"

namespace persona::server {
namespace {

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(const ServerOptions& options) {
  if (options.tls_cert_path.empty()) return grpc::InsecureServerCredentials();
  PERSONA_ASSIGN_OR_RETURN(std::string cert, ReadFileToString(options.tls_cert_path));
  PERSONA_ASSIGN_OR_RETURN(std::string key, ReadFileToString(options.tls_key_path));
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back({key, cert});
  if (!options.tls_client_ca_path.empty()) {
    PERSONA_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadFileToString(options.tls_client_ca_path));
    ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(ssl);
}

}  // namespace

absl::StatusOr<std::unique_ptr<model::GestureModel>> LoadServerModel(const ServerOptions& options) {
  model::ModelLoadOptions load;
  load.device = options.device;
  load.precision = options.precision;
  if (!options.model_dir.empty()) return model::LoadGestureModel(options.model_dir, load);
  if (EmbeddedModelWeights().empty()) {
    return absl::FailedPreconditionError(
        "this build embeds no default model (models/default/ was absent); pass --model=DIR");
  }
  return model::LoadGestureModelFromMemory(std::string(EmbeddedModelConfig()), std::string(EmbeddedModelWeights()),
                                           "embedded default model", load);
}

ServerApp::ServerApp(const ServerOptions& options)
    : options_(options), upload_budget_(options.max_total_upload_bytes) {}

ServerApp::~ServerApp() {
  if (server_ != nullptr) {
    options_.drain_deadline_seconds = 0;
    options_.metrics_linger_seconds = 0;
    DrainAndStop();
  }
}

absl::StatusOr<std::unique_ptr<ServerApp>> ServerApp::Start(const ServerOptions& options) {
  PERSONA_RETURN_IF_ERROR(model::ConfigureTorchRuntime(options.torch_threads, options.blas_threads));
  PERSONA_ASSIGN_OR_RETURN(auto model, LoadServerModel(options));
  return Start(options, std::move(model));
}

absl::StatusOr<std::unique_ptr<ServerApp>> ServerApp::Start(const ServerOptions& options,
                                                            std::unique_ptr<model::GestureModel> model) {
  if (model == nullptr) return absl::InvalidArgumentError("no model");
  std::unique_ptr<ServerApp> app(new ServerApp(options));
  app->registry_ = std::make_shared<prometheus::Registry>();
  app->metrics_ = std::make_unique<ServerMetrics>(
      app->registry_, BuildInfo{Version(), model->config().name, model->device(), model->precision()},
      options.max_sessions);

  engine::EngineOptions engine_options;
  engine_options.max_sessions = options.max_sessions;
  engine_options.worker.max_batch_size = options.max_batch_size;
  engine_options.worker.max_queue_delay = absl::Microseconds(options.max_queue_delay_ms * 1000);
  engine_options.worker.max_batch_wait = absl::Seconds(options.max_batch_wait_seconds);
  engine_options.admission.max_live_busy_share = options.max_live_busy_share;
  engine_options.worker.max_queued_jobs = options.max_queued_windows;
  engine_options.session.max_buffered_audio_seconds = options.max_buffered_audio_seconds;
  engine_options.session.max_stream_audio_seconds = options.max_stream_audio_seconds;
  PERSONA_ASSIGN_OR_RETURN(app->engine_,
                           engine::Engine::Create(std::move(model), engine_options, app->metrics_.get()));

  if (options.metrics_port >= 0) {
    PERSONA_ASSIGN_OR_RETURN(app->metrics_server_, MetricsHttpServer::Start(options.listen_address,
                                                                            options.metrics_port, app->registry_));
    app->metrics_port_ = app->metrics_server_->port();
  }

  app->context_.engine = app->engine_.get();
  app->context_.options = options;
  app->context_.metrics = app->metrics_.get();
  app->context_.registry = &app->streams_;
  app->context_.jobs = &app->jobs_;
  app->context_.upload_budget = &app->upload_budget_;
  app->style_imports_ = std::make_unique<BoundedWorkQueue>(1, static_cast<size_t>(options.max_queued_style_imports));
  app->context_.slow_requests = app->style_imports_.get();
  if (options.resume_window_seconds > 0) {
    std::string key;
    if (!options.resume_key_file.empty()) {
      PERSONA_ASSIGN_OR_RETURN(key, ReadResumeKeyFile(options.resume_key_file));
    } else {
      // Tokens resume on this process only (--resume_key_file shares a key).
      PERSONA_ASSIGN_OR_RETURN(key, RandomResumeKey());
    }
    PERSONA_ASSIGN_OR_RETURN(ResumeTokens tokens, ResumeTokens::Create(std::move(key), app->engine_->model_fingerprint(),
                                                                       options.resume_window_seconds));
    app->resume_tokens_ = std::make_unique<ResumeTokens>(std::move(tokens));
    app->context_.resume_tokens = app->resume_tokens_.get();
    app->context_.resumable_streams = &app->resumable_streams_;
  }
  app->service_ = std::make_unique<GestureService>(&app->context_);

  PERSONA_ASSIGN_OR_RETURN(auto credentials, Credentials(options));
  grpc::EnableDefaultHealthCheckService(true);
  // gRPC's built-in health service encodes its messages without protobuf, so
  // reflection finds grpc.health.v1 only if this binary links the generated
  // descriptor: touching it does, and grpcurl can then check health with no
  // .proto file (tests/clients/python checks it the way grpcurl does).
  (void)grpc::health::v1::HealthCheckRequest::descriptor();
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(HostPort(options.listen_address, options.port), credentials, &app->grpc_port_);
  builder.RegisterService(app->service_.get());
  // Room for a style clip in the config and a full audio chunk.
  builder.SetMaxReceiveMessageSize(static_cast<int>(std::max<int64_t>(2 * options.max_chunk_bytes, 16 << 20)));
  // Meeting clients keep hour-long streams alive with pings; accept them.
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  app->server_ = builder.BuildAndStart();
  if (app->server_ == nullptr || app->grpc_port_ == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot bind gRPC port ", HostPort(options.listen_address, options.port)));
  }
  grpc::HealthCheckServiceInterface* health = app->server_->GetHealthCheckService();
  health->SetServingStatus("", true);
  health->SetServingStatus(kReadinessService, true);
  app->housekeeping_ = std::thread([raw = app.get()] { raw->Housekeeping(); });

  const BlasInfo blas = DetectBlas();
  const model::TorchRuntimeInfo torch = model::GetTorchRuntimeInfo();
  PERSONA_LOG(Info) << "persona-server listening" << LogField("grpc_port", app->grpc_port_)
                    << LogField("metrics_port", app->metrics_port_) << LogField("version", Version())
                    << LogField("blas", blas.vendor) << LogField("blas_threads", blas.threads)
                    << LogField("torch_threads", torch.intra_op_threads)
                    << LogField("cpu_capability", torch.cpu_capability) << LogField("device", app->engine_->device())
                    << LogField("precision", app->engine_->precision())
                    << LogField("model", app->engine_->model_config().name)
                    << LogField("tls", !options.tls_cert_path.empty())
                    << LogField("resume", options.resume_window_seconds == 0  ? "off"
                                          : options.resume_key_file.empty() ? "this process"
                                                                              : "shared key");
  if (torch.intra_op_threads > 1 && !torch.omp_wait_policy_passive) {
    PERSONA_LOG(Warning) << "OMP_WAIT_POLICY is not PASSIVE: idle OpenMP threads will spin and slow "
                            "multi-threaded inference 2-3x; start the server with OMP_WAIT_POLICY=PASSIVE"
                         << LogField("torch_threads", torch.intra_op_threads);
  }
  if (!blas.optimized) {
    PERSONA_LOG(Warning) << "running on an unoptimised BLAS; model inference will be about "
                            "30x slower. Install libopenblas0-pthread."
                         << LogField("blas_library", blas.library_path);
  } else {
    PERSONA_LOG(Info) << "BLAS" << LogField("library", blas.library_path) << LogField("config", blas.config);
  }
  if (app->engine_->window_costs() != nullptr) {
    // What admission will take: operators compare it with the sweep.
    for (const engine::StreamProfile& profile : app->engine_->profiles()) {
      const double share = app->engine_->LiveStreamShare(profile);
      PERSONA_LOG(Info) << "live admission" << LogField("profile", profile.name())
                        << LogField("stream_share", share)
                        << LogField("streams_that_fit", share > 0 ? static_cast<int>(options.max_live_busy_share / share)
                                                                  : options.max_sessions);
    }
  }
  return app;
}

void ServerApp::Housekeeping() {
  bool ready = true;
  absl::Time last_tick = absl::InfinitePast();
  int previously_active = 0;
  while (!stop_housekeeping_.WaitForNotificationWithTimeout(absl::Milliseconds(100))) {
    const absl::Time now = absl::Now();
    streams_.CheckIdle(now);
    // The model keeps freed tensors in the heap (torch_runtime.cc raises
    // glibc's trim threshold to 512 MiB for speed), so memory would stay at
    // the highest concurrency ever reached: hand it back once the server
    // falls idle: no session in the engine and no RPC open (a Generate call
    // builds and sends its npz result after its session ended).
    const int active = engine_->active_sessions() + static_cast<int>(streams_.size());
    if (active == 0 && previously_active > 0) malloc_trim(0);
    previously_active = active;
    if (now - last_tick >= absl::Seconds(1)) {
      metrics_->Tick(now);
      last_tick = now;
    }
    // Readiness: not while draining, nor while every session slot is taken
    // or the device has no room for another live stream, so balancers send
    // new streams elsewhere.
    absl::MutexLock lock(&readiness_mu_);
    const bool now_ready = engine_->accepting_sessions() && engine_->active_sessions() < options_.max_sessions &&
                           engine_->LiveCapacity().ok();
    if (now_ready != ready) {
      server_->GetHealthCheckService()->SetServingStatus(kReadinessService, now_ready);
      ready = now_ready;
    }
  }
}

void ServerApp::DrainAndStop() {
  if (server_ == nullptr) return;
  metrics_->SetDraining(true);
  {
    absl::MutexLock lock(&readiness_mu_);
    engine_->StopAcceptingSessions();
    server_->GetHealthCheckService()->SetServingStatus(kReadinessService, false);
  }
  PERSONA_LOG(Info) << "draining" << LogField("active_sessions", engine_->active_sessions())
                    << LogField("deadline_seconds", options_.drain_deadline_seconds);
  // The port stays open while sessions finish: a new call gets UNAVAILABLE
  // "draining" and health answers NOT_SERVING, where a closed port would
  // read as a crash. Then Shutdown lets the last RPCs send their final
  // messages until the deadline and cancels what is left.
  const absl::Time deadline = absl::Now() + absl::Seconds(options_.drain_deadline_seconds);
  while (engine_->active_sessions() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(50));
  server_->Shutdown(absl::ToChronoTime(deadline));
  server_->Wait();
  // Every RPC is over: queued imports find their streams ended (and cancel
  // any session they open), and every job's session is cancelled or done.
  style_imports_->Stop();
  jobs_.JoinAll();
  stop_housekeeping_.Notify();
  if (housekeeping_.joinable()) housekeeping_.join();
  server_.reset();
  engine_.reset();
  if (metrics_server_ != nullptr && options_.metrics_linger_seconds > 0) {
    // The last sessions' counters are in the registry now; give the scraper
    // an interval to read them before the port closes.
    PERSONA_LOG(Info) << "drained; metrics linger" << LogField("seconds", options_.metrics_linger_seconds);
    absl::SleepFor(absl::Seconds(options_.metrics_linger_seconds));
  }
  metrics_server_.reset();
}

}  // namespace persona::server
