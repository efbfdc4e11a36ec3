#include "core/engine/session.h"

#include <algorithm>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

#include "core/audio/features.h"
#include "core/model/gesture_model.h"
#include "core/util/status_macros.h"

namespace persona::engine {
namespace {

// Pushed audio is fed to the timeline 0.1 s at a time (FeedTimeline).
constexpr size_t kFeedSliceSamples = audio::kSampleRateHz / 10;

double SamplesToSeconds(int64_t samples) { return static_cast<double>(samples) / audio::kSampleRateHz; }

WindowScheduler MakeScheduler(const SessionOptions& options) {
  if (!options.resume) return WindowScheduler(options.profile.plan, options.seed);
  return WindowScheduler(options.profile.plan, options.seed, options.resume->replay_window,
                         options.resume->content_tokens, options.resume->style_tokens);
}

SpeechTimeline MakeTimeline(const SessionOptions& options) {
  if (!options.resume) return SpeechTimeline();
  const int rate = options.audio.sample_rate_hz;
  return SpeechTimeline(options.resume->features,
                        InputSampleTo16k(ReplayInputSample(*options.resume, rate), rate));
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
      on_closed_(std::move(on_closed)),
      timeline_(MakeTimeline(options_)),
      transcript_(limits_.max_pending_words, worker_->model_config().text_buckets),
      scheduler_(MakeScheduler(options_)),
      finaliser_(options_.profile.plan, worker_->rest_pose(options_.speaker_index)) {
  if (options_.checkpoints) {
    resume_points_.push_back(options_.resume ? options_.resume->features : audio::FeatureResumePoint{});
  }
}

Session::~Session() {
  // The last owner let go without ending the stream: free its slot.
  absl::MutexLock lock(&mu_);
  if (!closed_) CloseLocked(SessionOutcome::kCancelled);
}

absl::Status Session::Start(std::weak_ptr<Session> self) {
  {
    absl::MutexLock lock(&input_mu_);
    const int64_t first_input_sample =
        options_.resume ? ReplayInputSample(*options_.resume, options_.audio.sample_rate_hz) : 0;
    PERSONA_ASSIGN_OR_RETURN(intake_, AudioIntake::Create(options_.audio, limits_.max_stream_audio_seconds,
                                                          first_input_sample));
  }
  absl::MutexLock lock(&mu_);
  self_ = std::move(self);
  if (options_.resume) {
    PERSONA_RETURN_IF_ERROR(finaliser_.Resume(options_.resume->replay_window, options_.resume->next_frame,
                                              options_.resume->assembler, options_.resume->handover_history));
    first_frame_latency_ = options_.resume->first_frame_latency_seconds;
  }
  if (!options_.style_references.empty()) {
    style_ready_ = false;
    std::weak_ptr<Session> weak = self_;
    PERSONA_RETURN_IF_ERROR(worker_->SubmitStyle(id_, options_.traffic, options_.style_references, [weak](auto style) {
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
  return Push([pcm](AudioIntake& intake, std::vector<float>* out) { return intake.PushPcm(pcm, out); }, !pcm.empty(),
              pause);
}

absl::Status Session::PushSamples(absl::Span<const float> mono, bool* pause) {
  return Push([mono](AudioIntake& intake, std::vector<float>* out) { return intake.PushMono(mono, out); },
              !mono.empty(), pause);
}

absl::Status Session::Push(absl::FunctionRef<absl::Status(AudioIntake&, std::vector<float>*)> produce, bool has_audio,
                           bool* pause) {
  absl::Status status;
  {
    absl::MutexLock input(&input_mu_);
    status = CheckAcceptsAudio();
    if (!status.ok()) return status;
    samples_16k_.clear();
    // Decoding and resampling are the costly part of a push; they run
    // outside mu_.
    status = produce(*intake_, &samples_16k_);
    if (status.ok()) status = FeedTimeline(samples_16k_, has_audio, pause);
  }
  if (!status.ok()) {
    absl::MutexLock lock(&mu_);
    FailLocked(status, /*notify_sink=*/false);
  }
  Deliver();
  return status;
}

absl::Status Session::FeedTimeline(absl::Span<const float> samples_16k, bool has_audio, bool* pause) {
  // Feature extraction needs mu_, which the worker's callbacks take too: a
  // large chunk goes in slices, so one session's push never holds up the
  // worker (and with it every other session) for more than a slice.
  absl::Span<const float> rest = samples_16k;
  do {
    const absl::Span<const float> slice = rest.subspan(0, kFeedSliceSamples);
    rest.remove_prefix(slice.size());
    absl::MutexLock lock(&mu_);
    if (closed_) return absl::FailedPreconditionError("session is closed");
    const absl::Time now = absl::Now();
    if (has_audio) timeline_.MarkAudioStarted(now);
    timeline_.Push(slice, now);
    if (observer_ != nullptr) {
      observer_->OnAudioReceived(options_.traffic, SamplesToSeconds(static_cast<int64_t>(slice.size())));
    }
    PERSONA_RETURN_IF_ERROR(MaybeSubmitLocked());
    // Pause only while a window is in the model or the style is being
    // encoded: their completion lifts it.
    if ((scheduler_.in_flight() || !style_ready_) &&
        BufferedAudioSecondsLocked() > limits_.max_buffered_audio_seconds) {
      paused_ = true;
    }
    if (rest.empty() && pause != nullptr) *pause = paused_;
  } while (!rest.empty());
  return absl::OkStatus();
}

absl::Status Session::AddWords(absl::Span<const WordTiming> words) {
  absl::MutexLock lock(&mu_);
  if (closed_) return absl::FailedPreconditionError("session is closed");
  return transcript_.Add(words);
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
    samples_16k_.clear();
    status = intake_->Finish(&samples_16k_);
    absl::MutexLock lock(&mu_);
    if (status.ok() && !closed_) {
      const absl::Time now = absl::Now();
      timeline_.Push(samples_16k_, now);
      timeline_.Finish(now);
      ended_ = true;
      scheduler_.SetTotalFrames(timeline_.frames_ready());
      if (scheduler_.complete()) {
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
  const int64_t consumed =
      std::max<int64_t>(0, audio::MotionFrameStartSample(std::max<int64_t>(0, scheduler_.next_window_start())));
  return SamplesToSeconds(timeline_.total_samples() - consumed);
}

absl::StatusOr<model::WindowRequest> Session::BuildRequestLocked() {
  const int64_t start = scheduler_.next_window_start(), frames = options_.profile.plan.window_frames;
  model::WindowRequest request;
  request.speaker_index = options_.speaker_index;
  request.style = style_;
  request.decoding = options_.profile.decoding;
  PERSONA_RETURN_IF_ERROR(timeline_.CopyWindow(start, frames, &request.audio_features,
                                               worker_->needs_mel() ? &request.mel_frames : nullptr));
  request.word_ids = transcript_.WordIds(start, frames);
  scheduler_.FillCarryOver(&request);
  return request;
}

absl::Status Session::MaybeSubmitLocked() {
  if (closed_ || !style_ready_ || !scheduler_.NextWindowReady(timeline_.frames_ready())) return absl::OkStatus();
  const int64_t k = scheduler_.next_window();
  absl::StatusOr<model::WindowRequest> request = BuildRequestLocked();
  absl::Status submitted = request.status();
  if (submitted.ok()) {
    std::weak_ptr<Session> weak = self_;
    submitted =
        worker_->SubmitWindow(id_, options_.traffic, *std::move(request),
                              [weak, k](absl::StatusOr<model::WindowResult> result, const JobStats& stats) {
                                if (auto session = weak.lock()) session->OnWindowDone(k, std::move(result), stats);
                              });
  }
  if (!submitted.ok()) {
    FailLocked(submitted, /*notify_sink=*/false);
    return submitted;
  }
  const int64_t keep_from = scheduler_.OnSubmitted();
  if (options_.checkpoints) {
    // The next window's resume point, while its frames are still here; none
    // for a window starting past the end of the audio (the stream completes
    // before it could resume).
    std::optional<audio::FeatureResumePoint> next;
    if (keep_from <= timeline_.frames_ready()) {
      absl::StatusOr<audio::FeatureResumePoint> point = timeline_.ResumePointAt(keep_from);
      if (!point.ok()) {
        const absl::Status internal = absl::InternalError(point.status().message());
        FailLocked(internal, /*notify_sink=*/false);
        return internal;
      }
      next = *std::move(point);
    }
    resume_points_.push_back(std::move(next));
  }
  timeline_.DiscardFeaturesBefore(keep_from);
  transcript_.DiscardEndedBefore(static_cast<double>(keep_from) / audio::kMotionFrameRateHz);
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
  if (!scheduler_.in_flight() || BufferedAudioSecondsLocked() < limits_.max_buffered_audio_seconds / 2) {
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
    if (closed_ || k != scheduler_.next_window()) return;
    compute_seconds_ += stats.compute_seconds;
    if (observer_ != nullptr) observer_->OnWindowCompute(options_.traffic, stats.compute_seconds);
    if (!result.ok()) {
      FailLocked(result.status(), /*notify_sink=*/true);
    } else {
      scheduler_.OnDecoded(*result);
      finaliser_.AddWindow(k, result->motion_features);
      EmitFinalLocked();
      if (options_.checkpoints) QueueCheckpointLocked(k);
      if (!closed_ && SubmitFromCallbackLocked()) MaybeLiftPauseLocked();
    }
  }
  Deliver();
}

void Session::QueueCheckpointLocked(int64_t k) {
  if (resume_points_.empty()) return;
  std::optional<audio::FeatureResumePoint> point = std::move(resume_points_.front());
  resume_points_.pop_front();
  // None once the stream is complete, or while its last frames wait for the
  // end of the audio.
  if (!point || closed_ || finaliser_.frames_emitted() != options_.profile.plan.FinalAfterWindow(k)) return;
  if (k % CheckpointIntervalWindows(options_.profile.plan) != 0) return;
  Outgoing out(Outgoing::kCheckpoint);
  SessionCheckpoint& checkpoint = out.checkpoint.emplace();
  checkpoint.seed = options_.seed;
  checkpoint.replay_window = k;
  checkpoint.next_frame = finaliser_.frames_emitted();
  checkpoint.content_tokens = scheduler_.previous_tokens();
  checkpoint.style_tokens = scheduler_.previous_style_tokens();
  checkpoint.features = *std::move(point);
  checkpoint.assembler = finaliser_.assembler_state();
  checkpoint.handover_history = finaliser_.handover_history();
  checkpoint.first_frame_latency_seconds = first_frame_latency_;
  outbox_.push_back(std::move(out));
}

void Session::EmitFinalLocked() {
  const bool complete = scheduler_.complete();
  const int64_t limit = ended_ ? timeline_.frames_ready() : std::numeric_limits<int64_t>::max();
  const bool first_frames = finaliser_.frames_emitted() == 0;
  Outgoing out;
  out.frames = finaliser_.PopFinal(limit, complete, [this](int64_t t) {
    mu_.AssertHeld();
    return timeline_.FrameRms(t);
  });
  if (!out.frames.empty()) {
    const absl::Time now = absl::Now();
    ReportFramesLocked(out.frames, now);
    if (first_frames && timeline_.first_audio_time() != absl::InfinitePast()) {
      first_frame_latency_ = absl::ToDoubleSeconds(now - timeline_.first_audio_time());
      if (observer_ != nullptr) observer_->OnFirstFrame(options_.traffic, options_.profile.kind, first_frame_latency_);
    }
    outbox_.push_back(std::move(out));
  }
  if (complete) {
    Outgoing finished(Outgoing::kFinished);
    finished.summary.frames = finaliser_.frames_emitted();
    finished.summary.audio_seconds = timeline_.received_seconds();
    finished.summary.compute_seconds = compute_seconds_;
    finished.summary.first_frame_latency_seconds = first_frame_latency_;
    if (style_ != nullptr) finished.summary.style_resembled_speakers = style_->resembled_speakers();
    outbox_.push_back(std::move(finished));
    CloseLocked(SessionOutcome::kCompleted);
  }
}

void Session::ReportFramesLocked(const std::vector<OutputFrame>& frames, absl::Time now) {
  for (const OutputFrame& frame : frames) {
    // Lag: since the arrival of the audio that completes the frame.
    const absl::Time arrived = timeline_.FrameCompletedAt(frame.index);
    if (observer_ != nullptr && arrived != absl::InfinitePast()) {
      observer_->OnFrameLag(options_.traffic, options_.profile.kind, absl::ToDoubleSeconds(now - arrived));
    }
  }
  timeline_.ReleaseFramesBefore(frames.back().index + 1);
  if (observer_ != nullptr) observer_->OnFramesEmitted(static_cast<int64_t>(frames.size()));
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
  if (observer_ != nullptr) observer_->OnSessionEnded(outcome, timeline_.received_seconds(), compute_seconds_);
  // Free the stream's buffers now rather than when the last reference goes.
  timeline_.Clear();
  transcript_.Clear();
  finaliser_.Clear();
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
      case Outgoing::kCheckpoint:
        sink_->OnCheckpoint(*item.checkpoint);
        break;
    }
  }
}

}  // namespace persona::engine
