// The StreamGestures RPC: a live session. Message order and the errors for
// each violation are specified in docs/api.md.
#ifndef PERSONA_SERVER_STREAM_GESTURES_H_
#define PERSONA_SERVER_STREAM_GESTURES_H_

#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/session_stream.h"

namespace persona::server {

class StreamGesturesStream
    : public SessionStream<persona::v1::StreamGesturesRequest, persona::v1::StreamGesturesResponse>,
      public Supersedable {
 public:
  StreamGesturesStream(grpc::ServerBidiReactor<persona::v1::StreamGesturesRequest,
                                               persona::v1::StreamGesturesResponse>* reactor,
                       grpc::CallbackServerContext* rpc_context, ServiceContext* context)
      : SessionStream(reactor, rpc_context, context, "StreamGestures") {}
  ~StreamGesturesStream() override;

  // Supersedable: the stream resumed on another call.
  void Supersede() override;

 protected:
  absl::Status HandleRequest(const persona::v1::StreamGesturesRequest& request) override;
  bool IsSlowToHandle(const persona::v1::StreamGesturesRequest& request) const override {
    return request.has_config() && HasStyleReference(request.config().options());
  }
  void OnHalfClose() override;
  bool WaitingForClientLocked() const override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !end_of_audio_; }
  // A resumed stream does not send the frames the client already has.
  void OnFrameBatch(const std::vector<engine::OutputFrame>& frames) override;
  // Each checkpoint becomes a ResumePoint with a signed token.
  void OnCheckpoint(const engine::SessionCheckpoint& checkpoint) override;

 private:
  absl::Status Configure(const persona::v1::SessionConfig& config);

  bool configured_ ABSL_GUARDED_BY(mu_) = false;
  bool end_of_audio_ ABSL_GUARDED_BY(mu_) = false;
  // What resume points need: the config's digest and the audio's rate.
  std::string config_digest_ ABSL_GUARDED_BY(mu_);
  std::string stream_id_ ABSL_GUARDED_BY(mu_);  // Kept across resumes.
  int sample_rate_hz_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t first_frame_to_send_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_STREAM_GESTURES_H_
