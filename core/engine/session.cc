#include "core/engine/session.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/model/gesture_model.h"
#include "core/util/status_macros.h"

namespace persona::engine {
namespace {

constexpr int kMelBins = audio::kNumMels;
// Pushed audio is fed to the feature extractor 0.1 s at a time (PushMono).
constexpr size_t kExtractSliceSamples = audio::kSampleRateHz / 10;

double SamplesToSeconds(int64_t samples) { return static_cast<double>(samples) / audio::kSampleRateHz; }

// Seeds differ per window but follow from the session seed alone.
uint64_t WindowSeed(uint64_t session_seed, int64_t window) {
  uint64_t x = session_seed + 0x9e3779b97f4a7c15ULL * static_cast<uint64_t>(window + 1);
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

}  // namespace

Session::Session(uint64_t id, SessionOptions options, const SessionLimits& limits,
                 std::shared_ptr<InferenceWorker> worker, std::shared_ptr<FrameSink> sink, EngineObserver* observer,
                 std::function<void(uint64_t)> on_closed)
    : id_(id),
      options_(std::move(options)),
      limits_(limits),
      worker_(std::move(worker)),
      sink_(std::move(sink)),
      observer_(observer),
      text_buckets_(worker_->model_config().text_buckets),
      on_closed_(std::move(on_closed)),
      decoder_(options_.audio.encoding, options_.audio.num_channels),
      overlap_add_(options_.profile.plan, motion::kFrameFeatureDims),
      assembler_(PostprocessOptions{}, worker_->rest_pose(options_.speaker_index)) {}

Session::~Session() {
  // The last owner let go without ending the stream: free its slot.
  absl::MutexLock lock(&mu_);
  if (!closed_) CloseLocked(SessionOutcome::kCancelled);
}

absl::Status Session::Start(std::weak_ptr<Session> self) {
  {
    absl::MutexLock lock(&input_mu_);
    PERSONA_ASSIGN_OR_RETURN(
        resampler_, audio::StreamingResampler::Create(options_.audio.sample_rate_hz, audio::kSampleRateHz));
  }
  absl::MutexLock lock(&mu_);
  self_ = std::move(self);
  if (!options_.style_references.empty()) {
    style_ready_ = false;
    std::weak_ptr<Session> weak = self_;
    PERSONA_RETURN_IF_ERROR(
        worker_->SubmitStyle(id_, options_.traffic, options_.style_references, [weak](auto style) {
          if (auto session = weak.lock()) session->OnStyleEncoded(std::move(style));
        }));
  }
  return absl::OkStatus();
}

absl::Status Session::CheckAcceptsAudio() {
  absl::MutexLock lock(&mu_);
  if (closed_) return absl::FailedPreconditionError("session is closed");
  if (ended_) return absl::FailedPreconditionError("audio after end of audio");
  return absl::OkStatus();
}

absl::Status Session::PushAudio(absl::string_view pcm, bool* pause) {
  absl::Status status;
  {
    absl::MutexLock input(&input_mu_);
    status = CheckAcceptsAudio();
    if (!status.ok()) return status;
    std::vector<float> mono;
    status = decoder_.Decode(pcm, &mono);
    if (status.ok()) status = PushMono(mono, pause);
  }
  if (!status.ok()) {
    absl::MutexLock lock(&mu_);
    FailLocked(status, /*notify_sink=*/false);
  }
  Deliver();
  return status;
}

absl::Status Session::PushSamples(absl::Span<const float> mono, bool* pause) {
  absl::Status status;
  {
    absl::MutexLock input(&input_mu_);
    status = CheckAcceptsAudio();
    if (!status.ok()) return status;
    status = PushMono(mono, pause);
  }
  if (!status.ok()) {
    absl::MutexLock lock(&mu_);
    FailLocked(status, /*notify_sink=*/false);
  }
  Deliver();
  return status;
}

absl::Status Session::PushMono(absl::Span<const float> mono, bool* pause) {
  for (float sample : mono) {
    if (!std::isfinite(sample)) return absl::InvalidArgumentError("audio holds NaN or Inf samples");
  }
  const double seconds_after =
      static_cast<double>(resampler_->input_samples() + static_cast<int64_t>(mono.size())) /
      options_.audio.sample_rate_hz;
  if (seconds_after > limits_.max_stream_audio_seconds) {
    return absl::OutOfRangeError(absl::StrCat("stream exceeds the maximum of ", limits_.max_stream_audio_seconds,
                                              " s of audio (max_stream_audio_seconds)"));
  }
  // Resampling is the costly part of a push; it runs outside mu_.
  std::vector<float> resampled;
  PERSONA_RETURN_IF_ERROR(resampler_->Process(mono, &resampled));
  // Feature extraction needs mu_, which the worker's callbacks take too: a
  // large chunk goes in slices, so one session's push never holds up the
  // worker (and with it every other session) for more than a slice.
  absl::Span<const float> rest(resampled);
  do {
    const absl::Span<const float> slice = rest.subspan(0, kExtractSliceSamples);
    rest.remove_prefix(slice.size());
    absl::MutexLock lock(&mu_);
    if (closed_) return absl::FailedPreconditionError("session is closed");
    const absl::Time now = absl::Now();
    if (first_audio_time_ == absl::InfinitePast() && !mono.empty()) first_audio_time_ = now;
    FeedExtractorLocked(slice);
    arrivals_.emplace_back(features_.total_samples(), now);
    if (observer_ != nullptr) observer_->OnAudioReceived(options_.traffic, SamplesToSeconds(static_cast<int64_t>(slice.size())));
    PERSONA_RETURN_IF_ERROR(MaybeSubmitLocked());
    // Pause only while a window is in the model or the style is being
    // encoded: their completion lifts it.
    if ((in_flight_ || !style_ready_) && BufferedAudioSecondsLocked() > limits_.max_buffered_audio_seconds) {
      paused_ = true;
    }
    if (rest.empty() && pause != nullptr) *pause = paused_;
  } while (!rest.empty());
  return absl::OkStatus();
}

void Session::FeedExtractorLocked(absl::Span<const float> samples_16k) {
  features_.Push(samples_16k);
  for (int64_t t = rms_first_frame_ + static_cast<int64_t>(rms_.size()); t < features_.num_frames_ready(); ++t) {
    const float* frame = features_.Frame(t);
    rms_.push_back(frame != nullptr ? frame[audio::kRmsFeature] : 0.0f);
  }
}

absl::Status Session::AddWords(absl::Span<const WordTiming> words) {
  absl::MutexLock lock(&mu_);
  if (closed_) return absl::FailedPreconditionError("session is closed");
  for (const WordTiming& word : words) {
    if (!(word.start_seconds >= 0) || !(word.end_seconds >= word.start_seconds) ||
        !std::isfinite(word.end_seconds)) {
      return absl::InvalidArgumentError(absl::StrCat("word '", word.word, "' has bad times [",
                                                     word.start_seconds, ", ", word.end_seconds, "]"));
    }
  }
  if (words_.size() + words.size() > limits_.max_pending_words) {
    return absl::ResourceExhaustedError(
        absl::StrCat("more than ", limits_.max_pending_words, " pending transcript words"));
  }
  words_.insert(words_.end(), words.begin(), words.end());
  return absl::OkStatus();
}

absl::Status Session::EndOfAudio() {
  absl::Status status;
  {
    absl::MutexLock input(&input_mu_);
    {
      absl::MutexLock lock(&mu_);
      if (closed_) return absl::FailedPreconditionError("session is closed");
      if (ended_) return absl::FailedPreconditionError("end of audio sent twice");
    }
    status = decoder_.Finish();
    std::vector<float> tail;
    if (status.ok()) status = resampler_->Flush(&tail);
    absl::MutexLock lock(&mu_);
    if (status.ok() && !closed_) {
      FeedExtractorLocked(tail);
      features_.Finish();
      FeedExtractorLocked({});
      ended_ = true;
      end_of_audio_time_ = absl::Now();
      total_frames_ = features_.num_frames_ready();
      window_count_ = total_frames_ == 0 ? 0 : options_.profile.plan.WindowCount(total_frames_);
      if (!in_flight_ && next_window_ >= window_count_) {
        EmitFinalLocked();  // Nothing (more) to generate.
      } else {
        status = MaybeSubmitLocked();
      }
    }
    if (!status.ok()) FailLocked(status, /*notify_sink=*/false);
  }
  Deliver();
  return status;
}

void Session::Cancel() {
  absl::MutexLock lock(&mu_);
  if (closed_) return;
  outbox_.clear();
  CloseLocked(SessionOutcome::kCancelled);
}

double Session::BufferedAudioSecondsLocked() const {
  const int64_t consumed = std::max<int64_t>(
      0, audio::MotionFrameStartSample(std::max<int64_t>(0, options_.profile.plan.WindowStart(next_window_))));
  return SamplesToSeconds(features_.total_samples() - consumed);
}

absl::StatusOr<model::WindowRequest> Session::BuildRequestLocked(int64_t k) {
  const WindowPlan& plan = options_.profile.plan;
  const int64_t start = plan.WindowStart(k), frames = plan.window_frames;
  model::WindowRequest request;
  request.speaker_index = options_.speaker_index;
  request.style = style_;
  request.decoding = options_.profile.decoding;
  request.seed = WindowSeed(options_.seed, k);

  request.audio_features.resize(static_cast<size_t>(frames) * audio::kFrameFeatureDims);
  // Pre-roll and padding past the end: silence at the stream's own log-mel
  // floor as of the window's last real frame (independent of chunking).
  const int64_t last_real = (total_frames_ >= 0 ? std::min(start + frames, total_frames_) : start + frames) - 1;
  const std::vector<float> silence = features_.SilenceFeaturesAt(last_real);
  for (int64_t i = 0; i < frames; ++i) {
    const int64_t t = start + i;
    const float* row = silence.data();
    if (t >= 0 && (total_frames_ < 0 || t < total_frames_)) {
      row = features_.Frame(t);
      if (row == nullptr) {
        return absl::InternalError(absl::StrCat("window ", k, " needs features of frame ", t,
                                                " that were already discarded"));
      }
    }
    std::copy_n(row, audio::kFrameFeatureDims, request.audio_features.begin() + i * audio::kFrameFeatureDims);
  }
  if (worker_->needs_mel()) {
    // The 100 Hz rows whose centres fall in the window's samples; the
    // pre-roll part of a window is silence.
    const int64_t mel_rows = frames * audio::kMelFrameRateHz / audio::kMotionFrameRateHz;
    const int64_t preroll_rows =
        start < 0 ? -start * audio::kMelFrameRateHz / audio::kMotionFrameRateHz : 0;
    const int64_t first_mel = audio::FirstMelFrameOf(std::max<int64_t>(start, 0));
    // Every band of a silent frame sits at the floor.
    request.mel_frames.assign(static_cast<size_t>(mel_rows) * kMelBins, silence[0]);
    for (int64_t n = 0; n + preroll_rows < mel_rows && first_mel + n < features_.num_mel_frames_ready(); ++n) {
      const float* row = features_.MelFrame(first_mel + n);
      if (row == nullptr) {
        return absl::InternalError(absl::StrCat("window ", k, " needs mel row ", first_mel + n,
                                                " that was already discarded"));
      }
      std::copy_n(row, kMelBins, request.mel_frames.begin() + (n + preroll_rows) * kMelBins);
    }
  }
  if (!words_.empty()) {
    request.word_ids.assign(static_cast<size_t>(frames), 0);
    for (int64_t i = 0; i < frames; ++i) {
      const double time = static_cast<double>(start + i) / audio::kMotionFrameRateHz;
      for (const WordTiming& word : words_) {
        if (word.start_seconds <= time && time <= word.end_seconds) {
          request.word_ids[i] = model::HashWord(word.word, text_buckets_);
          break;
        }
      }
    }
  }
  if (k > 0) {
    const int hop_tokens = plan.hop_tokens(), locked = plan.locked_prefix_tokens();
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      const auto& previous = previous_tokens_[part];
      request.locked_tokens[part].assign(previous.begin() + hop_tokens, previous.begin() + hop_tokens + locked);
      // The prefix keeps its style too, so its motion does not change at
      // the handover.
      const auto& style = previous_style_tokens_[part];
      if (!style.empty()) {
        const size_t layers = style.size() / previous.size();
        request.locked_style_tokens[part].assign(style.begin() + hop_tokens * layers,
                                                 style.begin() + (hop_tokens + locked) * layers);
      }
    }
  }
  return request;
}

absl::Status Session::MaybeSubmitLocked() {
  if (closed_ || in_flight_ || !style_ready_) return absl::OkStatus();
  const WindowPlan& plan = options_.profile.plan;
  const int64_t k = next_window_;
  if (window_count_ >= 0 && k >= window_count_) return absl::OkStatus();
  if (!ended_ && features_.num_frames_ready() < plan.WindowEnd(k)) return absl::OkStatus();

  absl::StatusOr<model::WindowRequest> request = BuildRequestLocked(k);
  absl::Status submitted = request.status();
  if (submitted.ok()) {
    std::weak_ptr<Session> weak = self_;
    // The audio this window adds to the stream (the first: all it covers).
    const int64_t new_frames = k == 0 ? std::max<int64_t>(0, plan.WindowEnd(0)) : plan.hop_frames;
    submitted = worker_->SubmitWindow(
        id_, {options_.traffic, static_cast<double>(new_frames) / audio::kMotionFrameRateHz}, *std::move(request),
        [weak, k](absl::StatusOr<model::WindowResult> result, const JobStats& stats) {
          if (auto session = weak.lock()) session->OnWindowDone(k, std::move(result), stats);
        });
  }
  if (!submitted.ok()) {
    FailLocked(submitted, /*notify_sink=*/false);
    return submitted;
  }
  in_flight_ = true;
  // Window k + 1 starts at WindowStart(k + 1): older features are done with.
  const int64_t keep_from = std::max<int64_t>(0, plan.WindowStart(k + 1));
  features_.DiscardFramesBefore(keep_from);
  features_.DiscardMelFramesBefore(audio::FirstMelFrameOf(keep_from));
  const double keep_seconds = static_cast<double>(keep_from) / audio::kMotionFrameRateHz;
  words_.erase(std::remove_if(words_.begin(), words_.end(),
                              [&](const WordTiming& w) { return w.end_seconds < keep_seconds; }),
               words_.end());
  return absl::OkStatus();
}

bool Session::SubmitFromCallbackLocked() {
  const absl::Status submitted = MaybeSubmitLocked();
  if (submitted.ok()) return true;
  // MaybeSubmitLocked closed the session; no caller hears its error here.
  Outgoing error(Outgoing::kError);
  error.status = submitted;
  outbox_.push_back(std::move(error));
  return false;
}

void Session::MaybeLiftPauseLocked() {
  if (!paused_ || closed_) return;
  if (!in_flight_ || BufferedAudioSecondsLocked() < limits_.max_buffered_audio_seconds / 2) {
    paused_ = false;
    outbox_.push_back(Outgoing(Outgoing::kCapacity));
  }
}

void Session::OnStyleEncoded(absl::StatusOr<std::shared_ptr<const model::StyleCondition>> style) {
  {
    absl::MutexLock lock(&mu_);
    if (closed_) return;
    if (!style.ok()) {
      // The code stays the model's: a bad clip is INVALID_ARGUMENT, a worker
      // that stopped UNAVAILABLE.
      FailLocked(absl::Status(style.status().code(), absl::StrCat("style reference: ", style.status().message())),
                 /*notify_sink=*/true);
    } else {
      style_ = *std::move(style);
      style_ready_ = true;
      if (SubmitFromCallbackLocked()) MaybeLiftPauseLocked();
    }
  }
  Deliver();
}

void Session::OnWindowDone(int64_t k, absl::StatusOr<model::WindowResult> result, const JobStats& stats) {
  {
    absl::MutexLock lock(&mu_);
    if (closed_ || k != next_window_) return;
    in_flight_ = false;
    compute_seconds_ += stats.compute_seconds;
    if (observer_ != nullptr) observer_->OnWindowCompute(options_.traffic, stats.compute_seconds);
    if (!result.ok()) {
      FailLocked(result.status(), /*notify_sink=*/true);
    } else {
      previous_tokens_ = result->content_tokens;
      previous_style_tokens_ = result->style_tokens;
      overlap_add_.AddWindow(k, result->motion_features);
      ++next_window_;
      EmitFinalLocked();
      if (!closed_ && SubmitFromCallbackLocked()) MaybeLiftPauseLocked();
    }
  }
  Deliver();
}

void Session::EmitFinalLocked() {
  const bool complete = ended_ && next_window_ >= window_count_;
  const int64_t limit = ended_ ? total_frames_ : std::numeric_limits<int64_t>::max();
  const int64_t first = overlap_add_.next_frame();
  scratch_.clear();
  const int64_t count = overlap_add_.PopFinal(limit, complete, &scratch_);
  const absl::Time now = absl::Now();
  Outgoing out;
  out.frames.reserve(static_cast<size_t>(count));
  for (int64_t i = 0; i < count; ++i) {
    const int64_t t = first + i;
    const float rms = t - rms_first_frame_ < static_cast<int64_t>(rms_.size()) ? rms_[t - rms_first_frame_] : 0.0f;
    OutputFrame frame = assembler_.Next(t, scratch_.data() + i * motion::kFrameFeatureDims, rms);
    frame.time_code_seconds = SamplesToSeconds(audio::MotionFrameStartSample(t));
    out.frames.push_back(frame);
    // Lag: since the arrival of the audio that completes frame t.
    const int64_t needed = std::min(audio::MotionFrameStartSample(t + 1), features_.total_samples());
    while (!arrivals_.empty() && arrivals_.front().first < needed) arrivals_.pop_front();
    const absl::Time arrived = !arrivals_.empty() ? arrivals_.front().second : end_of_audio_time_;
    if (observer_ != nullptr && arrived != absl::InfinitePast()) {
      observer_->OnFrameLag(options_.traffic, absl::ToDoubleSeconds(now - arrived));
    }
  }
  while (!rms_.empty() && rms_first_frame_ < first + count) {
    rms_.pop_front();
    ++rms_first_frame_;
  }
  if (count > 0) {
    if (frames_emitted_ == 0 && first_audio_time_ != absl::InfinitePast()) {
      first_frame_latency_ = absl::ToDoubleSeconds(now - first_audio_time_);
      if (observer_ != nullptr) observer_->OnFirstFrame(options_.traffic, first_frame_latency_);
    }
    frames_emitted_ += count;
    if (observer_ != nullptr) observer_->OnFramesEmitted(count);
    outbox_.push_back(std::move(out));
  }
  if (complete) {
    Outgoing finished(Outgoing::kFinished);
    finished.summary.frames = frames_emitted_;
    finished.summary.audio_seconds = SamplesToSeconds(features_.total_samples());
    finished.summary.compute_seconds = compute_seconds_;
    finished.summary.first_frame_latency_seconds = first_frame_latency_;
    if (style_ != nullptr) finished.summary.style_resembled_speakers = style_->resembled_speakers();
    outbox_.push_back(std::move(finished));
    CloseLocked(SessionOutcome::kCompleted);
  }
}

void Session::FailLocked(const absl::Status& status, bool notify_sink) {
  if (closed_) return;
  if (notify_sink) {
    Outgoing error(Outgoing::kError);
    error.status = status;
    outbox_.push_back(std::move(error));
  }
  CloseLocked(SessionOutcome::kFailed);
}

void Session::CloseLocked(SessionOutcome outcome) {
  closed_ = true;
  worker_->CancelOwner(id_);
  if (observer_ != nullptr) {
    observer_->OnSessionEnded(outcome, SamplesToSeconds(features_.total_samples()), compute_seconds_);
  }
  // Free the stream's buffers now rather than when the last reference goes.
  features_ = audio::StreamingFeatureExtractor();
  overlap_add_ = OverlapAdd(options_.profile.plan, motion::kFrameFeatureDims);
  rms_.clear();
  arrivals_.clear();
  words_.clear();
  words_.shrink_to_fit();
  if (on_closed_) {
    auto callback = std::move(on_closed_);
    on_closed_ = nullptr;
    callback(id_);
  }
}

void Session::Deliver() {
  {
    absl::MutexLock lock(&mu_);
    if (delivering_) return;
    delivering_ = true;
  }
  while (true) {
    Outgoing item;
    {
      absl::MutexLock lock(&mu_);
      if (outbox_.empty()) {
        delivering_ = false;
        return;
      }
      item = std::move(outbox_.front());
      outbox_.pop_front();
    }
    switch (item.kind) {
      case Outgoing::kFrames:
        sink_->OnFrames(std::move(item.frames));
        break;
      case Outgoing::kFinished:
        sink_->OnFinished(item.summary);
        break;
      case Outgoing::kError:
        sink_->OnError(item.status);
        break;
      case Outgoing::kCapacity:
        sink_->OnAudioCapacity();
        break;
    }
  }
}

}  // namespace persona::engine
