#include "server/generate.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/audio/audio_file.h"
#include "core/audio/resampler.h"
#include "core/motion/motion_clip.h"
#include "core/util/npy.h"
#include "core/util/status_macros.h"

namespace persona::server {
namespace {

constexpr size_t kNpzChunkBytes = 1 << 20;
constexpr int64_t kFeedSeconds = 1;  // Decode and push one second at a time.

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
      // The job pushes mono float samples at 16 kHz (resampling files itself).
      options.audio = engine::AudioFormat{16000, audio::PcmEncoding::kF32le, 1};
      // A batch job: its windows yield to live streams'.
      options.traffic = engine::TrafficClass::kBatch;
      if (absl::Status status =
              ApplyGenerationOptions(request.config().options(), *context_->engine, context_->options, &options);
          !status.ok()) {
        return status;
      }
      if (!persona::v1::ResultFormat_IsValid(request.config().result_format())) {
        return absl::InvalidArgumentError(
            absl::StrCat("config.result_format ", request.config().result_format(), " is not a ResultFormat"));
      }
      {
        absl::MutexLock lock(&mu_);
        configured_ = true;
        wants_npz_ = request.config().result_format() == persona::v1::RESULT_FORMAT_BEAT2_NPZ;
        file_name_ = request.config().file_name().empty() ? "upload" : request.config().file_name();
        betas_ = context_->engine->speaker_betas(options.speaker_index);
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
      // The budget counts the buffer's capacity, which this code grows
      // itself (doubling, up to max_upload_bytes), not only its size.
      const auto needed = static_cast<int64_t>(upload_.size() + chunk.size());
      if (needed > upload_reserved_bytes_) {
        const int64_t grown =
            std::min(std::max(needed, 2 * upload_reserved_bytes_), context_->options.max_upload_bytes);
        if (!context_->upload_budget->TryReserve(grown - upload_reserved_bytes_)) {
          return absl::ResourceExhaustedError(absl::StrCat(
              "uploads in progress hold the server's max_total_upload_bytes (",
              context_->upload_budget->capacity_bytes(), "); retry later or on another server"));
        }
        upload_reserved_bytes_ = grown;
        upload_.reserve(static_cast<size_t>(grown));
      }
      upload_ += chunk;
      return absl::OkStatus();
    }
    case Request::kWords:
      return AddWords(request.words());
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
  context_->jobs->Start([self] { self->RunJob(); });
}

absl::Status GenerateStream::FeedSession() {
  std::string bytes, name;
  bool npz;
  {
    absl::MutexLock lock(&mu_);
    bytes.swap(upload_);
    name = file_name_;
    npz = wants_npz_;
  }
  auto reader = audio::AudioBytesReader::Open(bytes, name);
  if (!reader.ok()) return absl::InvalidArgumentError(reader.status().message());
  // Known from the header, before any decoding, when the header says; the
  // limits are checked on the decoded audio either way (below, and the
  // session's max_stream_audio_seconds).
  const std::optional<double> seconds = (*reader)->duration_seconds();
  if (seconds && *seconds > context_->options.max_stream_audio_seconds) {
    return absl::OutOfRangeError(absl::StrCat(name, " is ", *seconds, " s long; max_stream_audio_seconds is ",
                                              context_->options.max_stream_audio_seconds));
  }
  if (npz && seconds && *seconds > kMaxNpzAudioSeconds) {
    return absl::OutOfRangeError(absl::StrCat(name, " is ", *seconds, " s long; npz results are limited to ",
                                              kMaxNpzAudioSeconds, " s, use RESULT_FORMAT_FRAMES"));
  }
  if (npz && seconds) {
    // Arrays sized once from the header (bounded just above): growing them
    // by doubling would hold the largest twice at each reallocation. What
    // the budget is charged follows the audio actually decoded (below).
    absl::MutexLock lock(&mu_);
    npz_.Reserve(static_cast<int64_t>(std::ceil(*seconds * audio::kMotionFrameRateHz)) + 1);
  }
  auto resampler = audio::StreamingResampler::Create((*reader)->sample_rate_hz(), audio::kSampleRateHz);
  if (!resampler.ok()) return resampler.status();
  const int64_t piece = (*reader)->sample_rate_hz() * kFeedSeconds;
  // The header's length can be wrong or missing: the npz bound (results are
  // built in memory) is checked again on what the file decodes to.
  const int64_t max_npz_samples = static_cast<int64_t>(kMaxNpzAudioSeconds * (*reader)->sample_rate_hz());
  int64_t decoded_samples = 0;
  std::vector<float> mono, resampled;
  bool end = false;
  while (!end) {
    if (absl::Status read = (*reader)->ReadMono(piece, &mono); !read.ok()) {
      return absl::InvalidArgumentError(read.message());
    }
    decoded_samples += static_cast<int64_t>(mono.size());
    if (npz && decoded_samples > max_npz_samples) {
      return absl::OutOfRangeError(absl::StrCat(name, " decodes to more than ", kMaxNpzAudioSeconds,
                                                " s; npz results are limited to that, use RESULT_FORMAT_FRAMES"));
    }
    resampled.clear();
    if (mono.empty()) {
      end = true;
      if (absl::Status flushed = (*resampler)->Flush(&resampled); !flushed.ok()) return flushed;
    } else if (absl::Status processed = (*resampler)->Process(mono, &resampled); !processed.ok()) {
      return processed;
    }
    if (npz) {
      PERSONA_RETURN_IF_ERROR(ReserveNpzResult(static_cast<int64_t>(resampled.size())));
    }
    // The client reads at its own pace; the engine must not run ahead of it.
    if (!AwaitOutputRoom()) return absl::OkStatus();  // Cancelled: nothing to report.
    bool pause = false;
    const uint64_t signals = capacity_signals();
    auto live = session();
    if (live == nullptr) return absl::OkStatus();
    if (absl::Status pushed = live->PushSamples(resampled, &pause); !pushed.ok()) return pushed;
    // Wait for the engine's capacity signal (or the end of the session).
    if (pause && !AwaitCapacitySince(signals)) return absl::OkStatus();
  }
  if (auto live = session()) return live->EndOfAudio();
  return absl::OkStatus();
}

GenerateStream::~GenerateStream() {
  ReleaseUpload();
  ReleaseNpzResult();
}

absl::Status GenerateStream::ReserveNpzResult(int64_t audio_samples_16k) {
  // Frames are round(30 D); one more per piece covers the rounding.
  const int64_t frames = audio_samples_16k * audio::kMotionFrameRateHz / audio::kSampleRateHz + 1;
  const int64_t bytes = frames * motion::Beat2NpzBuilder::kBytesPerFrame;
  if (!context_->upload_budget->TryReserve(bytes)) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "the npz result with the uploads and results in progress exceeds the server's max_total_upload_bytes (",
        context_->upload_budget->capacity_bytes(), "); retry later, on another server or with RESULT_FORMAT_FRAMES"));
  }
  absl::MutexLock lock(&mu_);
  npz_reserved_bytes_ += bytes;
  return absl::OkStatus();
}

void GenerateStream::ReleaseNpzResult() {
  int64_t reserved = 0;
  {
    absl::MutexLock lock(&mu_);
    reserved = std::exchange(npz_reserved_bytes_, 0);
    npz_ = motion::Beat2NpzBuilder();
  }
  if (reserved > 0) context_->upload_budget->Release(reserved);
}

void GenerateStream::ReleaseUpload() {
  int64_t reserved = 0;
  {
    absl::MutexLock lock(&mu_);
    reserved = std::exchange(upload_reserved_bytes_, 0);
    std::string().swap(upload_);
  }
  if (reserved > 0) context_->upload_budget->Release(reserved);
}

void GenerateStream::RunJob() {
  const absl::Status fed = FeedSession();
  ReleaseUpload();  // FeedSession has freed the file's bytes.
  if (!fed.ok()) {
    Fail(fed);
    return;
  }
  bool npz;
  {
    absl::MutexLock lock(&mu_);
    npz = wants_npz_;
  }
  if (npz) SendNpz();
}

void GenerateStream::SendNpz() {
  absl::StatusOr<NpzContents> npz = absl::InternalError("npz result missing");
  engine::SessionSummary summary;
  {
    absl::MutexLock lock(&mu_);
    // Until the engine has delivered everything (or the session is gone).
    auto done = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return finished_ || !session_open_locked(); };
    mu_.Await(absl::Condition(&done));
    if (!finished_) return;
    // BEAT2 files carry 300 betas; the speaker's, zero-padded.
    std::vector<float> betas = betas_;
    betas.resize(motion::kNumBetas, 0.0f);
    npz = npz_.Finish(betas);
    summary = summary_;
  }
  if (!npz.ok()) {
    Fail(npz.status());
    return;
  }
  bool cancelled = false;
  const absl::Status written = WriteNpzChunks(*npz, kNpzChunkBytes, [&](absl::string_view chunk) {
    if (!AwaitOutputRoom()) {
      cancelled = true;
      return false;
    }
    persona::v1::GenerateResponse response;
    response.set_npz_chunk(std::string(chunk));
    Send(std::move(response));
    return true;
  });
  npz = absl::CancelledError();  // Frees the arrays before the summary goes out.
  ReleaseNpzResult();
  if (cancelled) return;
  if (!written.ok()) {
    Fail(written);
    return;
  }
  SessionStream::OnSessionFinished(summary);
}

void GenerateStream::OnFrameBatch(const std::vector<engine::OutputFrame>& frames) {
  {
    absl::MutexLock lock(&mu_);
    if (wants_npz_) {
      for (const engine::OutputFrame& frame : frames) {
        npz_.AddFrame(frame.poses.data(), frame.expressions.data(), frame.transl.data());
      }
      return;
    }
  }
  SessionStream::OnFrameBatch(frames);
}

void GenerateStream::OnSessionFinished(const engine::SessionSummary& summary) {
  {
    absl::MutexLock lock(&mu_);
    if (wants_npz_) {
      // The job thread builds and sends the npz; the worker moves on.
      summary_ = summary;
      finished_ = true;
      return;
    }
  }
  SessionStream::OnSessionFinished(summary);
}

}  // namespace persona::server
