#include "client/commands.h"

#include <grpcpp/grpcpp.h>

#include <cstdio>
#include <cstdlib>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "proto/grpc/health/v1/health.grpc.pb.h"

ABSL_FLAG(std::string, server, "localhost:50051", "persona-server address HOST:PORT");
ABSL_FLAG(double, timeout_seconds, 10.0, "Deadline of unary calls");

namespace persona::client {
namespace {

int Health() {
  auto channel = grpc::CreateChannel(absl::GetFlag(FLAGS_server),
                                     grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(
      absl::Now() + absl::Seconds(absl::GetFlag(FLAGS_timeout_seconds))));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) {
    std::fprintf(stderr, "health check failed: %s\n", status.error_message().c_str());
    return EXIT_FAILURE;
  }
  const std::string name = grpc::health::v1::HealthCheckResponse::ServingStatus_Name(
      response.status());
  std::printf("%s\n", name.c_str());
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING
             ? EXIT_SUCCESS
             : EXIT_FAILURE;
}

}  // namespace

int RunCommand(const std::string& command) {
  if (command == "health") return Health();
  std::fprintf(stderr, "unknown command '%s' (stream, generate, info, health)\n",
               command.c_str());
  return EXIT_FAILURE;
}

}  // namespace persona::client
