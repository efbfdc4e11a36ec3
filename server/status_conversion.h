// The one conversion from absl::Status to grpc::Status, at the RPC edge.
// Abseil's canonical codes are gRPC's, so the code is cast 1:1.
#ifndef PERSONA_SERVER_STATUS_CONVERSION_H_
#define PERSONA_SERVER_STATUS_CONVERSION_H_

#include <grpcpp/support/status.h>

#include <string>

#include "absl/status/status.h"

namespace persona::server {

grpc::Status ToGrpcStatus(const absl::Status& status);

// "INVALID_ARGUMENT", ... for metrics labels and logs.
std::string GrpcCodeName(grpc::StatusCode code);

}  // namespace persona::server

#endif  // PERSONA_SERVER_STATUS_CONVERSION_H_
