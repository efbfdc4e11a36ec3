// The Generate RPC: a batch job over one uploaded audio file. The file is
// buffered (up to max_upload_bytes), decoded off the gRPC threads, and fed to
// an engine session as fast as the engine takes it; the result streams back
// as MotionFrames or as the chunked bytes of a BEAT2 npz.
#ifndef PERSONA_SERVER_GENERATE_H_
#define PERSONA_SERVER_GENERATE_H_

#include <string>
#include <vector>

#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/session_stream.h"

namespace persona::server {

class GenerateStream : public SessionStream<persona::v1::GenerateRequest, persona::v1::GenerateResponse> {
 public:
  GenerateStream(grpc::ServerBidiReactor<persona::v1::GenerateRequest, persona::v1::GenerateResponse>* reactor,
                 ServiceContext* context)
      : SessionStream(reactor, context, "Generate") {}

  void OnAudioCapacity() override;

 protected:
  absl::Status HandleRequest(const persona::v1::GenerateRequest& request) override;
  void OnHalfClose() override;
  bool WaitingForClientLocked() const override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !uploaded_; }
  void OnFrameBatch(const std::vector<engine::OutputFrame>& frames) override;
  void OnSessionFinished(const engine::SessionSummary& summary) override;

 private:
  // Decodes the upload and feeds the session; runs on its own thread.
  void RunJob();

  bool configured_ ABSL_GUARDED_BY(mu_) = false;
  bool uploaded_ ABSL_GUARDED_BY(mu_) = false;
  bool wants_npz_ ABSL_GUARDED_BY(mu_) = false;
  bool capacity_ ABSL_GUARDED_BY(mu_) = true;
  std::string file_name_ ABSL_GUARDED_BY(mu_);
  std::string upload_ ABSL_GUARDED_BY(mu_);
  std::vector<engine::OutputFrame> npz_frames_ ABSL_GUARDED_BY(mu_);
  int speaker_index_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_GENERATE_H_
