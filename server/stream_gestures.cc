#include "server/stream_gestures.h"

#include "absl/strings/str_cat.h"

namespace persona::server {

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
    case Request::kConfig: {
      if (configured) return absl::FailedPreconditionError("SessionConfig sent twice");
      auto options = SessionOptionsFromProto(request.config(), *context_->engine, context_->options);
      if (!options.ok()) return options.status();
      {
        absl::MutexLock lock(&mu_);
        configured_ = true;
      }
      return OpenSession(*std::move(options), request.config().options().output());
    }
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
