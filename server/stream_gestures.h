// The StreamGestures RPC: a live session. Message order and the errors for
// each violation are specified in docs/api.md.
#ifndef PERSONA_SERVER_STREAM_GESTURES_H_
#define PERSONA_SERVER_STREAM_GESTURES_H_

#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/session_stream.h"

namespace persona::server {

class StreamGesturesStream
    : public SessionStream<persona::v1::StreamGesturesRequest, persona::v1::StreamGesturesResponse> {
 public:
  StreamGesturesStream(grpc::ServerBidiReactor<persona::v1::StreamGesturesRequest,
                                               persona::v1::StreamGesturesResponse>* reactor,
                       grpc::CallbackServerContext* rpc_context, ServiceContext* context)
      : SessionStream(reactor, rpc_context, context, "StreamGestures") {}

 protected:
  absl::Status HandleRequest(const persona::v1::StreamGesturesRequest& request) override;
  bool IsSlowToHandle(const persona::v1::StreamGesturesRequest& request) const override {
    return request.has_config() && HasStyleReference(request.config().options());
  }
  void OnHalfClose() override;
  bool WaitingForClientLocked() const override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !end_of_audio_; }

 private:
  bool configured_ ABSL_GUARDED_BY(mu_) = false;
  bool end_of_audio_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_STREAM_GESTURES_H_
