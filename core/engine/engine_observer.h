// EngineObserver: hooks through which the engine reports what operators
// chart (batch sizes, queue waits, lags, sessions). The server implements it
// with Prometheus; core/ stays free of any metrics library. Every method may
// be called concurrently from the worker and the RPC threads, so
// implementations must be thread-safe and fast. Defaults do nothing.
#ifndef PERSONA_CORE_ENGINE_ENGINE_OBSERVER_H_
#define PERSONA_CORE_ENGINE_ENGINE_OBSERVER_H_

#include <cstdint>

namespace persona::engine {

enum class SessionOutcome { kCompleted, kCancelled, kFailed };

// Who waits for a session's frames. A live stream (StreamGestures: a meeting
// client, an avatar on screen) is served before batch work (Generate jobs)
// on the same device and is counted apart in the latency metrics, so
// dashboards show what live users see.
enum class TrafficClass { kLive, kBatch };
inline constexpr TrafficClass kTrafficClasses[] = {TrafficClass::kLive, TrafficClass::kBatch};
// "live" or "batch": the metrics' `traffic` label.
inline const char* TrafficClassName(TrafficClass traffic) {
  return traffic == TrafficClass::kLive ? "live" : "batch";
}

// profile.h: quality, low_latency, live (the metrics' `profile` label; their
// lags differ 30-fold, so dashboards show them apart).
enum class ProfileKind;

class EngineObserver {
 public:
  virtual ~EngineObserver() = default;
  // One model call: its size and wall time.
  virtual void OnBatch(int batch_size, double compute_seconds) {}
  // A window waited this long in the queue.
  virtual void OnQueueWait(double seconds) {}
  virtual void OnQueueDepth(int depth) {}
  // Frames delivered to a sink, with the lag of each: time since the audio
  // that completes the frame arrived.
  virtual void OnFramesEmitted(int64_t count) {}
  virtual void OnFrameLag(TrafficClass traffic, ProfileKind profile, double lag_seconds) {}
  // First audio received -> first frame delivered.
  virtual void OnFirstFrame(TrafficClass traffic, ProfileKind profile, double latency_seconds) {}
  virtual void OnAudioReceived(TrafficClass traffic, double seconds) {}
  // A window of a `traffic` session came back: its share of the model call.
  virtual void OnWindowCompute(TrafficClass traffic, double compute_seconds) {}
  virtual void OnActiveSessions(int count) {}
  // The share of the device the open live streams need, as admission
  // prices them (admission.h; 0 while admission is off).
  virtual void OnLiveStreamsShare(double share) {}
  // A session ended; its audio and model seconds give the real-time factor.
  virtual void OnSessionEnded(SessionOutcome outcome, double audio_seconds, double compute_seconds) {}
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_ENGINE_OBSERVER_H_
