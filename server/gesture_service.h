// GestureService: the persona.v1.GestureService implementation on gRPC's
// callback API. Each RPC gets a reactor; none of its reactions block.
// Thread-safe.
#ifndef PERSONA_SERVER_GESTURE_SERVICE_H_
#define PERSONA_SERVER_GESTURE_SERVICE_H_

#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/session_stream.h"

namespace persona::server {

class GestureService final : public persona::v1::GestureService::CallbackService {
 public:
  // `context` must outlive the service and every RPC it serves.
  explicit GestureService(ServiceContext* context) : context_(context) {}

  grpc::ServerBidiReactor<persona::v1::StreamGesturesRequest, persona::v1::StreamGesturesResponse>*
  StreamGestures(grpc::CallbackServerContext* context) override;
  grpc::ServerBidiReactor<persona::v1::GenerateRequest, persona::v1::GenerateResponse>* Generate(
      grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* GetModelInfo(grpc::CallbackServerContext* context,
                                         const persona::v1::GetModelInfoRequest* request,
                                         persona::v1::ModelInfo* response) override;

 private:
  ServiceContext* const context_;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_GESTURE_SERVICE_H_
