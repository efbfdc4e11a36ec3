// The Generate RPC: a batch job over one uploaded audio file. The upload is
// buffered (up to max_upload_bytes); a job thread checks the file's length
// from its header, then decodes it piece by piece and feeds the engine
// session as fast as the engine and the client's reading allow. The result
// streams back as MotionFrames or as the chunked bytes of a BEAT2 npz: its
// arrays grow frame by frame as the engine delivers (charged, with the
// upload, to the server's max_total_upload_bytes) and the zip is written
// chunk by chunk on the job thread as the client reads, never whole.
#ifndef PERSONA_SERVER_GENERATE_H_
#define PERSONA_SERVER_GENERATE_H_

#include <string>
#include <vector>

#include "core/motion/motion_clip.h"
#include "proto/persona/v1/gesture_service.grpc.pb.h"
#include "server/session_stream.h"

namespace persona::server {

// Longest audio a Generate call may ask to receive as one npz (the result's
// arrays are assembled in memory: 1484 bytes a frame, 160 MB for an hour,
// charged to max_total_upload_bytes); longer files must use
// RESULT_FORMAT_FRAMES.
inline constexpr double kMaxNpzAudioSeconds = 3600;

class GenerateStream : public SessionStream<persona::v1::GenerateRequest, persona::v1::GenerateResponse> {
 public:
  GenerateStream(grpc::ServerBidiReactor<persona::v1::GenerateRequest, persona::v1::GenerateResponse>* reactor,
                 grpc::CallbackServerContext* rpc_context, ServiceContext* context)
      : SessionStream(reactor, rpc_context, context, "Generate") {}
  ~GenerateStream() override;

 protected:
  absl::Status HandleRequest(const persona::v1::GenerateRequest& request) override;
  bool IsSlowToHandle(const persona::v1::GenerateRequest& request) const override {
    return request.has_config() && HasStyleReference(request.config().options());
  }
  void OnHalfClose() override;
  bool WaitingForClientLocked() const override ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !uploaded_; }
  void OnFrameBatch(const std::vector<engine::OutputFrame>& frames) override;
  void OnSessionFinished(const engine::SessionSummary& summary) override;

 private:
  // Decodes the upload, feeds the session, and for npz results sends them.
  void RunJob();
  absl::Status FeedSession();
  // Waits until the client has read enough of the output; false if the
  // session ended meanwhile.
  void SendNpz();
  // Frees the buffered upload and gives its bytes back to the server's
  // upload budget. Idempotent.
  void ReleaseUpload();
  // Takes what `audio_samples_16k` more of audio adds to the npz result from
  // the server's byte budget; RESOURCE_EXHAUSTED when it is spent.
  absl::Status ReserveNpzResult(int64_t audio_samples_16k);
  // Frees the npz result and gives its bytes back. Idempotent.
  void ReleaseNpzResult();

  bool configured_ ABSL_GUARDED_BY(mu_) = false;
  bool uploaded_ ABSL_GUARDED_BY(mu_) = false;
  bool wants_npz_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;  // npz: the engine is done.
  std::string file_name_ ABSL_GUARDED_BY(mu_);
  std::string upload_ ABSL_GUARDED_BY(mu_);
  // upload_'s capacity, taken from context_->upload_budget.
  int64_t upload_reserved_bytes_ ABSL_GUARDED_BY(mu_) = 0;
  motion::Beat2NpzBuilder npz_ ABSL_GUARDED_BY(mu_);
  // The npz result's share of context_->upload_budget.
  int64_t npz_reserved_bytes_ ABSL_GUARDED_BY(mu_) = 0;
  engine::SessionSummary summary_ ABSL_GUARDED_BY(mu_);
  std::vector<float> betas_ ABSL_GUARDED_BY(mu_);  // Copied at config: the engine may go first.
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_GENERATE_H_
