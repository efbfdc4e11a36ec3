#include "server/gesture_service.h"

#include "absl/random/random.h"
#include "absl/strings/str_format.h"
#include "server/generate.h"
#include "server/stream_gestures.h"

namespace persona::server {

std::string NewSessionId() {
  static absl::Mutex mu;
  static absl::BitGen* generator = new absl::BitGen();
  absl::MutexLock lock(&mu);
  return absl::StrFormat("s-%016x", absl::Uniform<uint64_t>(*generator));
}

grpc::ServerBidiReactor<persona::v1::StreamGesturesRequest, persona::v1::StreamGesturesResponse>*
GestureService::StreamGestures(grpc::CallbackServerContext* rpc_context) {
  return new SessionReactor<StreamGesturesStream>(rpc_context, context_);
}

grpc::ServerBidiReactor<persona::v1::GenerateRequest, persona::v1::GenerateResponse>* GestureService::Generate(
    grpc::CallbackServerContext* rpc_context) {
  return new SessionReactor<GenerateStream>(rpc_context, context_);
}

grpc::ServerUnaryReactor* GestureService::GetModelInfo(grpc::CallbackServerContext* context,
                                                       const persona::v1::GetModelInfoRequest*,
                                                       persona::v1::ModelInfo* response) {
  *response = MakeModelInfo(*context_->engine, context_->options);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace persona::server
