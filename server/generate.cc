#include "server/generate.h"

#include <thread>

#include "absl/strings/str_cat.h"
#include "core/audio/audio_file.h"
#include "core/motion/motion_clip.h"

namespace persona::server {
namespace {

constexpr size_t kNpzChunkBytes = 1 << 20;
constexpr size_t kFeedSamples = 16000;  // One second per push.

}  // namespace

absl::Status GenerateStream::HandleRequest(const persona::v1::GenerateRequest& request) {
  using Request = persona::v1::GenerateRequest;
  bool configured;
  {
    absl::MutexLock lock(&mu_);
    configured = configured_;
  }
  if (request.message_case() == Request::MESSAGE_NOT_SET) {
    return absl::InvalidArgumentError("empty GenerateRequest (no message set)");
  }
  if (!configured && request.message_case() != Request::kConfig) {
    return absl::FailedPreconditionError("the first message must be a GenerateConfig");
  }
  switch (request.message_case()) {
    case Request::kConfig: {
      if (configured) return absl::FailedPreconditionError("GenerateConfig sent twice");
      engine::SessionOptions options;
      // The decoded file arrives as 16 kHz mono floats.
      options.audio = engine::AudioFormat{16000, audio::PcmEncoding::kF32le, 1};
      if (absl::Status status =
              ApplyGenerationOptions(request.config().options(), *context_->engine, context_->options, &options);
          !status.ok()) {
        return status;
      }
      {
        absl::MutexLock lock(&mu_);
        configured_ = true;
        wants_npz_ = request.config().result_format() == persona::v1::RESULT_FORMAT_BEAT2_NPZ;
        file_name_ = request.config().file_name().empty() ? "upload" : request.config().file_name();
        speaker_index_ = options.speaker_index;
      }
      return OpenSession(std::move(options), request.config().options().output());
    }
    case Request::kFileChunk: {
      const std::string& chunk = request.file_chunk();
      if (static_cast<int64_t>(chunk.size()) > context_->options.max_chunk_bytes) {
        return absl::InvalidArgumentError(absl::StrCat("file chunk of ", chunk.size(),
                                                       " bytes exceeds max_chunk_bytes (",
                                                       context_->options.max_chunk_bytes, ")"));
      }
      absl::MutexLock lock(&mu_);
      if (static_cast<int64_t>(upload_.size() + chunk.size()) > context_->options.max_upload_bytes) {
        return absl::InvalidArgumentError(absl::StrCat("upload exceeds max_upload_bytes (",
                                                       context_->options.max_upload_bytes, ")"));
      }
      upload_ += chunk;
      return absl::OkStatus();
    }
    case Request::kWords: {
      auto words = WordsFromProto(request.words());
      if (!words.ok()) return words.status();
      auto live = session();
      if (live == nullptr) return absl::CancelledError("session ended");
      return live->AddWords(*words);
    }
    default:
      return absl::InvalidArgumentError("unknown GenerateRequest message");
  }
}

void GenerateStream::OnHalfClose() {
  bool configured;
  {
    absl::MutexLock lock(&mu_);
    configured = configured_;
    uploaded_ = configured;
  }
  if (!configured) {
    Fail(absl::FailedPreconditionError("stream closed before a GenerateConfig"));
    return;
  }
  // Decoding a long file takes real CPU time: never on a gRPC thread.
  auto self = std::static_pointer_cast<GenerateStream>(shared_from_this());
  std::thread([self] { self->RunJob(); }).detach();
}

void GenerateStream::OnAudioCapacity() {
  {
    absl::MutexLock lock(&mu_);
    capacity_ = true;
  }
  SessionStream::OnAudioCapacity();
}

void GenerateStream::RunJob() {
  std::string bytes, name;
  {
    absl::MutexLock lock(&mu_);
    bytes.swap(upload_);
    name = file_name_;
  }
  auto samples = audio::LoadMono16kBytes(bytes, name);
  bytes.clear();
  bytes.shrink_to_fit();
  if (!samples.ok()) {
    Fail(absl::InvalidArgumentError(samples.status().message()));
    return;
  }
  for (size_t offset = 0; offset < samples->size(); offset += kFeedSamples) {
    auto live = session();
    if (live == nullptr) return;  // Cancelled or failed meanwhile.
    const size_t count = std::min(kFeedSamples, samples->size() - offset);
    bool pause = false;
    if (absl::Status status = live->PushSamples(absl::MakeConstSpan(samples->data() + offset, count), &pause);
        !status.ok()) {
      Fail(status);
      return;
    }
    if (pause) {
      absl::MutexLock lock(&mu_);
      capacity_ = false;
      // Wakes on OnAudioCapacity; the timeout re-checks for cancellation.
      while (!capacity_) {
        mu_.AwaitWithTimeout(absl::Condition(&capacity_), absl::Milliseconds(200));
        if (!capacity_ && !session_open_locked()) return;
      }
    }
  }
  if (auto live = session()) {
    if (absl::Status status = live->EndOfAudio(); !status.ok()) Fail(status);
  }
}

void GenerateStream::OnFrameBatch(const std::vector<engine::OutputFrame>& frames) {
  {
    absl::MutexLock lock(&mu_);
    if (wants_npz_) {
      npz_frames_.insert(npz_frames_.end(), frames.begin(), frames.end());
      return;
    }
  }
  SessionStream::OnFrameBatch(frames);
}

void GenerateStream::OnSessionFinished(const engine::SessionSummary& summary) {
  std::vector<engine::OutputFrame> frames;
  int speaker = 0;
  bool npz = false;
  {
    absl::MutexLock lock(&mu_);
    npz = wants_npz_;
    frames.swap(npz_frames_);
    speaker = speaker_index_;
  }
  if (npz) {
    auto bytes = motion::WriteBeat2NpzBytes(FramesToClip(frames, context_->engine->speaker_betas(speaker)));
    if (!bytes.ok()) {
      Fail(bytes.status());
      return;
    }
    for (size_t offset = 0; offset < bytes->size(); offset += kNpzChunkBytes) {
      persona::v1::GenerateResponse response;
      response.set_npz_chunk(bytes->substr(offset, kNpzChunkBytes));
      Send(std::move(response));
    }
  }
  SessionStream::OnSessionFinished(summary);
}

}  // namespace persona::server
