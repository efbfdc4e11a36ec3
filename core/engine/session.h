// Session: one speaker's live stream through the engine, a thin thread-safe
// shell over single-purpose parts:
//   AudioIntake      client PCM -> 16 kHz mono (decode, resample, limits)
//   SpeechTimeline   features, per-frame RMS and arrival times
//   TranscriptWindow pending words -> word ids per window
//   WindowScheduler  the next window, its locked prefix and seed
//   FrameFinaliser   overlap-add, post-processing, time codes
// The Session decides when each runs: it submits one window at a time to the
// InferenceWorker once its audio is in, delivers each frame to its FrameSink
// as soon as no later window can change it, applies flow control and reports
// metrics. Everything it retains is bounded by the window size and
// max_buffered_audio_seconds, whatever the stream's length.
//
// Thread-safe: the RPC layer calls PushAudio/AddWords/EndOfAudio/Cancel
// from its threads while the worker delivers results on its own. Sink calls
// are made without the session's locks held, one at a time and in order.
// Decoding and resampling run under a separate input lock, so a large chunk
// never holds up the worker, which only needs the state lock.
#ifndef PERSONA_CORE_ENGINE_SESSION_H_
#define PERSONA_CORE_ENGINE_SESSION_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "absl/types/span.h"

#include "core/engine/audio_intake.h"
#include "core/engine/engine_observer.h"
#include "core/engine/frame_finaliser.h"
#include "core/engine/frame_sink.h"
#include "core/engine/inference_worker.h"
#include "core/engine/session_options.h"
#include "core/engine/speech_timeline.h"
#include "core/engine/transcript_window.h"
#include "core/engine/window_scheduler.h"

namespace persona::engine {

class Session {
 public:
  // Use Engine::OpenSession. `on_closed` runs once, after the last sink call
  // or cancellation.
  Session(uint64_t id, SessionOptions options, const SessionLimits& limits, std::shared_ptr<InferenceWorker> worker,
          std::shared_ptr<FrameSink> sink, EngineObserver* observer, std::function<void(uint64_t)> on_closed);
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
  ~Session();

  // Submits the style reference, if any. Call once after construction.
  absl::Status Start(std::weak_ptr<Session> self);

  // Raw PCM bytes in the session's encoding, any split. An error closes the
  // session and is returned to the caller only (the sink is not told):
  // INVALID_ARGUMENT for NaN/Inf samples, FAILED_PRECONDITION after
  // EndOfAudio or once closed, OUT_OF_RANGE past max_stream_audio_seconds,
  // RESOURCE_EXHAUSTED when the inference queue is full. `*pause` becomes
  // true when the caller should stop sending until
  // FrameSink::OnAudioCapacity(); it is only set while a window is in the
  // model, whose completion will lift it.
  absl::Status PushAudio(absl::string_view pcm, bool* pause) ABSL_LOCKS_EXCLUDED(input_mu_, mu_);
  // The same for mono float samples at the session's sample rate.
  absl::Status PushSamples(absl::Span<const float> mono, bool* pause) ABSL_LOCKS_EXCLUDED(input_mu_, mu_);
  // Transcript words for the semantic predictor (optional).
  absl::Status AddWords(absl::Span<const WordTiming> words) ABSL_LOCKS_EXCLUDED(mu_);
  // No more audio. Every frame owed (round(30 D) for D seconds) follows, then
  // OnFinished. INVALID_ARGUMENT for a partial trailing sample; errors are
  // returned only, like PushAudio's.
  absl::Status EndOfAudio() ABSL_LOCKS_EXCLUDED(input_mu_, mu_);
  // Frees the stream's buffers now. No sink call is made after Cancel
  // returns, except one a delivery already under way is making.
  void Cancel() ABSL_LOCKS_EXCLUDED(mu_);

  uint64_t id() const { return id_; }

 private:
  // Tests read the sizes of the session's buffers through it
  // (tests/core/engine/session_test_peer.h).
  friend class SessionTestPeer;

  struct Outgoing {
    enum Kind { kFrames, kFinished, kError, kCapacity, kCheckpoint };
    Outgoing() = default;
    explicit Outgoing(Kind k) : kind(k) {}
    Kind kind = kFrames;
    std::vector<OutputFrame> frames;
    SessionSummary summary;
    absl::Status status;
    std::optional<SessionCheckpoint> checkpoint;  // Only for kCheckpoint.
  };

  // Produces 16 kHz samples from the intake (under input_mu_, outside mu_)
  // and feeds them to the timeline: the body of PushAudio and PushSamples.
  // `has_audio`: the call carries audio (the resampler may hold it back).
  absl::Status Push(absl::FunctionRef<absl::Status(AudioIntake&, std::vector<float>*)> produce, bool has_audio,
                    bool* pause) ABSL_LOCKS_EXCLUDED(input_mu_, mu_);
  absl::Status FeedTimeline(absl::Span<const float> samples_16k, bool has_audio, bool* pause)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(input_mu_);
  absl::Status CheckAcceptsAudio() ABSL_LOCKS_EXCLUDED(mu_);
  // Submits the next window if its audio is complete and none is in flight.
  // A failure (queue full, worker stopping) closes the session and is
  // returned; the caller decides whether the sink hears of it.
  absl::Status MaybeSubmitLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // MaybeSubmitLocked for the worker's callbacks: a refusal goes to the sink
  // as an error. False when it refused (the session is closed).
  bool SubmitFromCallbackLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<model::WindowRequest> BuildRequestLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // After a window or end of audio: lift a pause the engine can no longer
  // lift itself, or once the backlog has halved.
  void MaybeLiftPauseLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void OnWindowDone(int64_t k, absl::StatusOr<model::WindowResult> result, const JobStats& stats);
  void OnStyleEncoded(absl::StatusOr<std::shared_ptr<const model::StyleCondition>> style);
  // After window k's final frames: where the stream could resume from.
  void QueueCheckpointLocked(int64_t k) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Moves the frames that became final to the outbox (all remaining ones
  // when the stream is complete) and finishes the session when done.
  void EmitFinalLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Lag and first-frame metrics for frames about to be sent.
  void ReportFramesLocked(const std::vector<OutputFrame>& frames, absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void FailLocked(const absl::Status& status, bool notify_sink) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void CloseLocked(SessionOutcome outcome) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  double BufferedAudioSecondsLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Delivers the outbox to the sink; re-entrant calls return at once and
  // their items go out with the outer call's.
  void Deliver();

  const uint64_t id_;
  const SessionOptions options_;
  const SessionLimits limits_;
  // Shared with the Engine, which stops it before letting go (engine.h): a
  // session outliving the Engine holds a stopped worker, never a freed one.
  const std::shared_ptr<InferenceWorker> worker_;
  const std::shared_ptr<FrameSink> sink_;
  EngineObserver* const observer_;  // Must outlive the session (the Engine's owner's).
  std::function<void(uint64_t)> on_closed_;
  std::weak_ptr<Session> self_;

  // Lock order: input_mu_, then mu_.
  absl::Mutex input_mu_;                                            // The producer side: one push at a time.
  std::unique_ptr<AudioIntake> intake_ ABSL_GUARDED_BY(input_mu_);  // Set by Start.
  std::vector<float> samples_16k_ ABSL_GUARDED_BY(input_mu_);       // Reused between pushes.

  mutable absl::Mutex mu_;  // Everything the worker touches.
  SpeechTimeline timeline_ ABSL_GUARDED_BY(mu_);
  TranscriptWindow transcript_ ABSL_GUARDED_BY(mu_);
  WindowScheduler scheduler_ ABSL_GUARDED_BY(mu_);
  FrameFinaliser finaliser_ ABSL_GUARDED_BY(mu_);

  // With options_.checkpoints: the feature resume points of the window in
  // flight (front) and of the next one, taken before their frames are
  // discarded (none for a window past the end of the audio).
  std::deque<std::optional<audio::FeatureResumePoint>> resume_points_ ABSL_GUARDED_BY(mu_);

  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  bool ended_ ABSL_GUARDED_BY(mu_) = false;
  bool style_ready_ ABSL_GUARDED_BY(mu_) = true;
  bool paused_ ABSL_GUARDED_BY(mu_) = false;
  std::shared_ptr<const model::StyleCondition> style_ ABSL_GUARDED_BY(mu_);
  double compute_seconds_ ABSL_GUARDED_BY(mu_) = 0;
  double first_frame_latency_ ABSL_GUARDED_BY(mu_) = 0;

  std::deque<Outgoing> outbox_ ABSL_GUARDED_BY(mu_);
  bool delivering_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_SESSION_H_
