// Session: one speaker's live stream through the engine. It decodes and
// resamples the client's PCM, extracts features incrementally, submits one
// window at a time to the InferenceWorker (window k > 0 locks the last
// tokens of window k - 1 as its prefix), blends decoded windows with
// overlap-add, post-processes them and delivers each frame to its FrameSink
// as soon as no later window can change it. Everything it retains is bounded
// by the window size and max_buffered_audio_seconds, whatever the stream's
// length.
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
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "core/audio/features.h"
#include "core/audio/pcm_decoder.h"
#include "core/audio/resampler.h"
#include "core/engine/engine_observer.h"
#include "core/engine/frame_assembler.h"
#include "core/engine/frame_sink.h"
#include "core/engine/inference_worker.h"
#include "core/engine/overlap_add.h"
#include "core/engine/profile.h"

namespace persona::engine {

struct AudioFormat {
  int sample_rate_hz = 16000;  // 8000..48000
  audio::PcmEncoding encoding = audio::PcmEncoding::kS16le;
  int num_channels = 1;
};

// A transcript word with its time in the session's audio.
struct WordTiming {
  std::string word;
  double start_seconds = 0;
  double end_seconds = 0;
};

struct SessionOptions {
  AudioFormat audio;
  int speaker_index = 0;
  // Clips whose style the styled parts follow (see GestureModel::EncodeStyles);
  // empty: the speaker's own style. Encoded once, on the worker.
  std::vector<model::StyleReference> style_references;
  StreamProfile profile;
  uint64_t seed = 0;
  // kBatch for Generate jobs: their windows wait while live ones are queued.
  TrafficClass traffic = TrafficClass::kLive;
};

struct SessionLimits {
  // Audio received but not yet consumed by a window. Beyond it PushAudio asks
  // the caller to pause until FrameSink::OnAudioCapacity.
  double max_buffered_audio_seconds = 30.0;
  // Total audio per stream; more is OUT_OF_RANGE.
  double max_stream_audio_seconds = 4 * 3600.0;
  // Pending transcript words.
  size_t max_pending_words = 4096;
};

class Session {
 public:
  // Use Engine::OpenSession. `on_closed` runs once, after the last sink call
  // or cancellation.
  Session(uint64_t id, SessionOptions options, const SessionLimits& limits,
          std::shared_ptr<InferenceWorker> worker, std::shared_ptr<FrameSink> sink, EngineObserver* observer,
          std::function<void(uint64_t)> on_closed);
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
    enum Kind { kFrames, kFinished, kError, kCapacity };
    Outgoing() = default;
    explicit Outgoing(Kind k) : kind(k) {}
    Kind kind = kFrames;
    std::vector<OutputFrame> frames;
    SessionSummary summary;
    absl::Status status;
  };

  // Resamples (under input_mu_, outside mu_) and feeds the extractor.
  absl::Status PushMono(absl::Span<const float> mono, bool* pause) ABSL_EXCLUSIVE_LOCKS_REQUIRED(input_mu_);
  absl::Status CheckAcceptsAudio() ABSL_LOCKS_EXCLUDED(mu_);
  void FeedExtractorLocked(absl::Span<const float> samples_16k) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Submits the next window if its audio is complete and none is in flight.
  // A failure (queue full, worker stopping) closes the session and is
  // returned; the caller decides whether the sink hears of it.
  absl::Status MaybeSubmitLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // MaybeSubmitLocked for the worker's callbacks: a refusal goes to the sink
  // as an error. False when it refused (the session is closed).
  bool SubmitFromCallbackLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<model::WindowRequest> BuildRequestLocked(int64_t k) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // After a window or end of audio: lift a pause the engine can no longer
  // lift itself, or once the backlog has halved.
  void MaybeLiftPauseLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void OnWindowDone(int64_t k, absl::StatusOr<model::WindowResult> result, const JobStats& stats);
  void OnStyleEncoded(absl::StatusOr<std::shared_ptr<const model::StyleCondition>> style);
  // Blends nothing new; moves final frames to the outbox (all remaining ones
  // when the stream is complete) and finishes the session when done.
  void EmitFinalLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void FailLocked(const absl::Status& status, bool notify_sink) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void CloseLocked(SessionOutcome outcome) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  double BufferedAudioSecondsLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Delivers the outbox to the sink; re-entrant calls return at once and
  // their items go out with the outer call's.
  void Deliver();

  const uint64_t id_;
  const SessionOptions options_;
  const SessionLimits limits_;
  // Used only while the session is open; the Engine cancels every open
  // session before the worker goes away.
  // Shared with the Engine, which stops it before letting go (engine.h).
  const std::shared_ptr<InferenceWorker> worker_;
  const std::shared_ptr<FrameSink> sink_;
  EngineObserver* const observer_;  // Must outlive the session (the Engine's owner's).
  const int text_buckets_;
  std::function<void(uint64_t)> on_closed_;
  std::weak_ptr<Session> self_;

  // Lock order: input_mu_, then mu_.
  absl::Mutex input_mu_;  // The producer side: one push at a time.
  audio::PcmDecoder decoder_ ABSL_GUARDED_BY(input_mu_);
  std::unique_ptr<audio::StreamingResampler> resampler_ ABSL_GUARDED_BY(input_mu_);

  mutable absl::Mutex mu_;  // Everything the worker touches.
  audio::StreamingFeatureExtractor features_ ABSL_GUARDED_BY(mu_);
  OverlapAdd overlap_add_ ABSL_GUARDED_BY(mu_);
  FrameAssembler assembler_ ABSL_GUARDED_BY(mu_);
  std::vector<float> scratch_ ABSL_GUARDED_BY(mu_);

  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  bool ended_ ABSL_GUARDED_BY(mu_) = false;
  bool style_ready_ ABSL_GUARDED_BY(mu_) = true;
  bool in_flight_ ABSL_GUARDED_BY(mu_) = false;
  bool paused_ ABSL_GUARDED_BY(mu_) = false;
  std::shared_ptr<const model::StyleCondition> style_ ABSL_GUARDED_BY(mu_);
  int64_t next_window_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t total_frames_ ABSL_GUARDED_BY(mu_) = -1;  // Known at end of audio.
  int64_t window_count_ ABSL_GUARDED_BY(mu_) = -1;
  std::array<std::vector<int32_t>, motion::kNumBodyParts> previous_tokens_ ABSL_GUARDED_BY(mu_);
  std::array<std::vector<int32_t>, motion::kNumBodyParts> previous_style_tokens_ ABSL_GUARDED_BY(mu_);
  std::vector<WordTiming> words_ ABSL_GUARDED_BY(mu_);

  // Per-frame audio RMS from rms_first_frame_ on, for silence detection.
  std::deque<float> rms_ ABSL_GUARDED_BY(mu_);
  int64_t rms_first_frame_ ABSL_GUARDED_BY(mu_) = 0;
  // Arrival time of each received chunk, by its last 16 kHz sample, for lag.
  std::deque<std::pair<int64_t, absl::Time>> arrivals_ ABSL_GUARDED_BY(mu_);
  absl::Time first_audio_time_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  absl::Time end_of_audio_time_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  int64_t frames_emitted_ ABSL_GUARDED_BY(mu_) = 0;
  double compute_seconds_ ABSL_GUARDED_BY(mu_) = 0;
  double first_frame_latency_ ABSL_GUARDED_BY(mu_) = 0;

  std::deque<Outgoing> outbox_ ABSL_GUARDED_BY(mu_);
  bool delivering_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_SESSION_H_
