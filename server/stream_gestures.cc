#include "server/stream_gestures.h"

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/engine/session_checkpoint.h"
#include "core/util/status_macros.h"

namespace persona::server {

absl::Status StreamGesturesStream::Configure(const persona::v1::SessionConfig& config) {
  PERSONA_ASSIGN_OR_RETURN(engine::SessionOptions options,
                           SessionOptionsFromProto(config, *context_->engine, context_->options));
  const ResumeTokens* tokens = context_->resume_tokens;
  const std::string digest = tokens != nullptr ? SessionConfigDigest(config) : std::string();
  int64_t first_frame = 0;
  std::string stream_id;
  if (config.has_resume()) {
    if (tokens == nullptr) {
      return absl::FailedPreconditionError("this server does not resume streams (resume_window_seconds is 0)");
    }
    PERSONA_ASSIGN_OR_RETURN(ResumedStream resumed, tokens->Open(config.resume().token(), digest, absl::Now()));
    engine::SessionCheckpoint& checkpoint = resumed.checkpoint;
    stream_id = resumed.stream_id;
    const uint64_t wanted = config.resume().next_frame_index();
    if (wanted < static_cast<uint64_t>(checkpoint.next_frame)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "resume.next_frame_index ", wanted, " is before the token's frame ", checkpoint.next_frame,
          ": the frames between were sent before the token; resume with the latest token received"));
    }
    // Past the windows before the next checkpoint the client would have had
    // a later token.
    const uint64_t latest = static_cast<uint64_t>(
        checkpoint.next_frame + engine::CheckpointIntervalWindows(options.profile.plan) * options.profile.plan.hop_frames);
    if (wanted > latest) {
      return absl::InvalidArgumentError(absl::StrCat("resume.next_frame_index ", wanted,
                                                     " is past the frames sent before the next token (at most ",
                                                     latest, "); resume with the latest token received"));
    }
    first_frame = static_cast<int64_t>(wanted);
    options.seed = checkpoint.seed;
    options.resume = std::move(checkpoint);
  }
  options.checkpoints = tokens != nullptr;
  if (tokens != nullptr && stream_id.empty()) stream_id = NewSessionId();
  {
    absl::MutexLock lock(&mu_);
    configured_ = true;
    config_digest_ = digest;
    stream_id_ = stream_id;
    sample_rate_hz_ = options.audio.sample_rate_hz;
    first_frame_to_send_ = first_frame;
  }
  if (tokens != nullptr && context_->resumable_streams != nullptr) {
    // The call this one resumes, if still open here, gives up its session
    // (and slot) first.
    auto self = std::dynamic_pointer_cast<Supersedable>(shared_from_this());
    if (auto previous = context_->resumable_streams->Register(stream_id, self)) previous->Supersede();
  }
  const bool resumed = options.resume.has_value();
  PERSONA_RETURN_IF_ERROR(OpenSession(std::move(options), config.options().output(), first_frame));
  if (resumed && context_->metrics != nullptr) context_->metrics->OnStreamResumed();
  return absl::OkStatus();
}

StreamGesturesStream::~StreamGesturesStream() {
  if (context_->resumable_streams == nullptr) return;
  std::string id;
  {
    absl::MutexLock lock(&mu_);
    id = stream_id_;
  }
  if (!id.empty()) context_->resumable_streams->Unregister(id, this);
}

void StreamGesturesStream::Supersede() {
  Fail(absl::AbortedError("the stream continued on a new connection (resumed with its token)"));
}

void StreamGesturesStream::OnFrameBatch(const std::vector<engine::OutputFrame>& frames) {
  int64_t first;
  {
    absl::MutexLock lock(&mu_);
    first = first_frame_to_send_;
  }
  if (frames.empty() || frames.front().index >= first) {
    SessionStream::OnFrameBatch(frames);
    return;
  }
  std::vector<engine::OutputFrame> unsent;
  for (const engine::OutputFrame& frame : frames) {
    if (frame.index >= first) unsent.push_back(frame);
  }
  if (!unsent.empty()) SessionStream::OnFrameBatch(unsent);
}

void StreamGesturesStream::OnCheckpoint(const engine::SessionCheckpoint& checkpoint) {
  std::string digest, stream_id;
  int rate;
  {
    absl::MutexLock lock(&mu_);
    digest = config_digest_;
    stream_id = stream_id_;
    rate = sample_rate_hz_;
  }
  const ResumeTokens* tokens = context_->resume_tokens;
  if (tokens == nullptr) return;
  persona::v1::StreamGesturesResponse response;
  persona::v1::ResumePoint* point = response.mutable_resume();
  point->set_token(tokens->Issue(checkpoint, digest, stream_id, absl::Now()));
  point->set_next_frame_index(static_cast<uint64_t>(checkpoint.next_frame));
  point->set_audio_sample(static_cast<uint64_t>(engine::ReplayInputSample(checkpoint, rate)));
  point->set_words_from_seconds(engine::ReplayStartSeconds(checkpoint));
  point->set_valid_for_seconds(tokens->valid_for_seconds());
  Send(std::move(response));
}

absl::Status StreamGesturesStream::HandleRequest(const persona::v1::StreamGesturesRequest& request) {
  using Request = persona::v1::StreamGesturesRequest;
  bool configured, ended;
  {
    absl::MutexLock lock(&mu_);
    configured = configured_;
    ended = end_of_audio_;
  }
  if (request.message_case() == Request::MESSAGE_NOT_SET) {
    return absl::InvalidArgumentError("empty StreamGesturesRequest (no message set)");
  }
  if (!configured && request.message_case() != Request::kConfig) {
    return absl::FailedPreconditionError("the first message must be a SessionConfig");
  }
  if (ended) return absl::FailedPreconditionError("message after EndOfAudio");

  switch (request.message_case()) {
    case Request::kConfig:
      if (configured) return absl::FailedPreconditionError("SessionConfig sent twice");
      return Configure(request.config());
    case Request::kAudio: {
      const std::string& data = request.audio().data();
      if (static_cast<int64_t>(data.size()) > context_->options.max_chunk_bytes) {
        return absl::InvalidArgumentError(absl::StrCat("audio chunk of ", data.size(),
                                                       " bytes exceeds max_chunk_bytes (",
                                                       context_->options.max_chunk_bytes, ")"));
      }
      auto live = session();
      if (live == nullptr) return absl::CancelledError("session ended");
      bool pause = false;
      const uint64_t signals = capacity_signals();
      if (absl::Status status = live->PushAudio(data, &pause); !status.ok()) return status;
      if (pause) PauseReadingUnlessSignalledSince(signals);
      return absl::OkStatus();
    }
    case Request::kWords:
      return AddWords(request.words());
    case Request::kEndOfAudio: {
      {
        absl::MutexLock lock(&mu_);
        end_of_audio_ = true;
      }
      auto live = session();
      if (live == nullptr) return absl::CancelledError("session ended");
      return live->EndOfAudio();
    }
    default:
      return absl::InvalidArgumentError("unknown StreamGesturesRequest message");
  }
}

void StreamGesturesStream::OnHalfClose() {
  bool configured, ended;
  {
    absl::MutexLock lock(&mu_);
    configured = configured_;
    ended = end_of_audio_;
    end_of_audio_ = true;
  }
  if (!configured) {
    Fail(absl::FailedPreconditionError("stream closed before a SessionConfig"));
    return;
  }
  // Closing the send side without EndOfAudio ends the audio too.
  if (!ended) {
    if (auto live = session()) {
      if (absl::Status status = live->EndOfAudio(); !status.ok()) Fail(status);
    }
  }
}

}  // namespace persona::server
