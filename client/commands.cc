#include "client/commands.h"

#include <grpcpp/grpcpp.h>

#include <cstdio>
#include <cstdlib>

#include "absl/flags/flag.h"
#include "absl/strings/str_format.h"
#include "client/client_common.h"
#include "nlohmann/json.hpp"
#include "proto/grpc/health/v1/health.grpc.pb.h"
#include "proto/persona/v1/gesture_service.grpc.pb.h"

ABSL_FLAG(std::string, service, "", "health: service name to check (\"\" = liveness, "
                                    "persona.v1.GestureService = readiness)");

namespace persona::client {
namespace {

// The serving status name of `service`, or the RPC error.
absl::StatusOr<std::string> CheckHealth(const std::shared_ptr<grpc::Channel>& channel, const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(UnaryDeadline());
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

}  // namespace

int RunHealth() {
  auto channel = MakeChannelOrReport();
  if (channel == nullptr) return EXIT_FAILURE;
  auto serving = CheckHealth(channel, absl::GetFlag(FLAGS_service));
  if (!serving.ok()) {
    std::fprintf(stderr, "health check failed: %s\n", serving.status().ToString().c_str());
    return EXIT_FAILURE;
  }
  std::printf("%s\n", serving->c_str());
  return *serving == "SERVING" ? EXIT_SUCCESS : EXIT_FAILURE;
}

int RunInfo() {
  auto channel = MakeChannelOrReport();
  if (channel == nullptr) return EXIT_FAILURE;
  auto stub = persona::v1::GestureService::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(UnaryDeadline());
  persona::v1::ModelInfo info;
  const grpc::Status status = stub->GetModelInfo(&context, persona::v1::GetModelInfoRequest(), &info);
  if (!status.ok()) {
    std::fprintf(stderr, "GetModelInfo failed: %s\n", status.error_message().c_str());
    return EXIT_FAILURE;
  }
  const auto live = CheckHealth(channel, "");
  const auto ready = CheckHealth(channel, "persona.v1.GestureService");
  std::printf("model %s (%s), speech encoder %s, on %s in %s; server %s\n", info.model_name().c_str(),
              info.model_config().c_str(), info.speech_encoder().c_str(), info.device().c_str(),
              info.precision().c_str(), info.server_version().c_str());
  std::printf("health: live %s, ready %s\n", live.ok() ? live->c_str() : "ERROR", ready.ok() ? ready->c_str() : "ERROR");
  for (const auto& speaker : info.speakers()) {
    std::printf("speaker %s (%s)%s%s\n", speaker.id().c_str(), speaker.name().c_str(),
                speaker.id() == info.default_speaker_id() ? " default" : "",
                speaker.has_default_style() ? ", own style" : "");
  }
  for (const auto& profile : info.profiles()) {
    std::printf("profile %s: window %u frames, hop %u, %u locked tokens, %u steps, algorithmic latency %.2f s%s\n",
                profile.name().c_str(), profile.window_frames(), profile.hop_frames(),
                profile.locked_prefix_tokens(), profile.decoding_steps(), profile.algorithmic_latency_seconds(),
                profile.body_delay_frames() > 0
                    ? absl::StrFormat(", body %u frames behind the face", profile.body_delay_frames()).c_str()
                    : "");
  }
  const auto& limits = info.limits();
  std::printf("limits: %u sessions, %u-byte chunks, %u..%u Hz, idle %.0f s, %.0f s per stream, %llu-byte uploads\n",
              limits.max_sessions(), limits.max_chunk_bytes(), limits.min_sample_rate_hz(),
              limits.max_sample_rate_hz(), limits.idle_timeout_seconds(), limits.max_stream_audio_seconds(),
              static_cast<unsigned long long>(limits.max_upload_bytes()));
  if (JsonOutput()) {
    nlohmann::json json = {{"command", "info"},
                           {"model", info.model_name()},
                           {"config", info.model_config()},
                           {"device", info.device()},
                           {"speakers", info.speakers_size()},
                           {"live", live.ok() ? *live : "ERROR"},
                           {"ready", ready.ok() ? *ready : "ERROR"}};
    std::printf("%s\n", json.dump().c_str());
  }
  return EXIT_SUCCESS;
}

int RunCommand(const std::string& command) {
  if (command == "stream") return RunStream();
  if (command == "generate") return RunGenerate();
  if (command == "info") return RunInfo();
  if (command == "health") return RunHealth();
  if (command == "preview") return RunPreview();
  std::fprintf(stderr, "unknown command '%s' (stream, generate, info, health, preview)\n", command.c_str());
  return 2;
}

}  // namespace persona::client
