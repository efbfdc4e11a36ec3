// ServerMetrics: persona-server's Prometheus metrics (docs/metrics.md lists
// every name). It is the engine's EngineObserver and the RPC layer's error
// counter. prometheus-cpp's metrics are thread-safe, so every method may be
// called from any thread.
#ifndef PERSONA_SERVER_METRICS_H_
#define PERSONA_SERVER_METRICS_H_

#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <array>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/engine/engine_observer.h"
#include "core/engine/profile.h"

namespace persona::server {

struct BuildInfo {
  std::string version, model, device, precision;
};

class ServerMetrics : public engine::EngineObserver {
 public:
  ServerMetrics(std::shared_ptr<prometheus::Registry> registry, const BuildInfo& build, int max_sessions);

  // EngineObserver.
  void OnBatch(int batch_size, double compute_seconds) override;
  void OnQueueWait(double seconds) override;
  void OnQueueDepth(int depth) override;
  void OnFramesEmitted(int64_t count) override;
  void OnFrameLag(engine::TrafficClass traffic, engine::ProfileKind profile, double lag_seconds) override;
  void OnFirstFrame(engine::TrafficClass traffic, engine::ProfileKind profile, double latency_seconds) override;
  void OnAudioReceived(engine::TrafficClass traffic, double seconds) override;
  void OnWindowCompute(engine::TrafficClass traffic, double compute_seconds) override;
  void OnActiveSessions(int count) override;
  void OnLiveStreamsShare(double share) override { live_streams_share_.Set(share); }

  // A session RPC (StreamGestures, Generate) ended with `code_name` ("OK",
  // "INVALID_ARGUMENT", ...): counted in persona_rpcs_total, unless OK in
  // persona_rpc_errors_total, and when it had opened a session in
  // persona_sessions_total by the code's outcome (OK completed, CANCELLED
  // cancelled, any other failed).
  void OnRpcFinished(const std::string& rpc, const std::string& code_name, bool opened_session);
  // A StreamGestures call continued a dropped stream from its resume token.
  void OnStreamResumed() { stream_resumes_.Increment(); }
  void SetDraining(bool draining);
  // Recomputes the one-minute real-time factors and the model's busy share;
  // called about once a second.
  void Tick(absl::Time now);

  int active_sessions() const;

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Gauge& sessions_active_;
  prometheus::Family<prometheus::Counter>& sessions_total_;
  prometheus::Family<prometheus::Counter>& rpc_errors_;
  prometheus::Family<prometheus::Counter>& rpcs_total_;
  prometheus::Counter& frames_;
  prometheus::Counter& stream_resumes_;
  prometheus::Counter& compute_seconds_;
  // One per TrafficClass, indexed by it (the `traffic` label).
  std::array<prometheus::Counter*, 2> audio_seconds_{};
  std::array<prometheus::Counter*, 2> session_compute_seconds_{};
  // By traffic, then profile.
  std::array<std::array<prometheus::Histogram*, engine::kNumProfileKinds>, 2> first_frame_latency_{};
  std::array<std::array<prometheus::Histogram*, engine::kNumProfileKinds>, 2> lag_{};
  std::array<prometheus::Gauge*, 2> realtime_factor_{};
  prometheus::Histogram& window_compute_;
  prometheus::Histogram& queue_wait_;
  prometheus::Histogram& batch_size_;
  prometheus::Gauge& queue_depth_;
  prometheus::Gauge& model_busy_ratio_;
  prometheus::Gauge& live_streams_share_;
  prometheus::Gauge& draining_;

  std::pair<prometheus::Counter*, prometheus::Counter*> CountersLocked(const std::string& rpc,
                                                                      const std::string& code_name)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  mutable absl::Mutex mu_;
  // "rpc/code" -> (persona_rpcs_total, persona_rpc_errors_total or null for
  // OK); every session RPC x code is created at 0 up front, so rate() sees
  // a series before its first increment.
  std::map<std::string, std::pair<prometheus::Counter*, prometheus::Counter*>> rpc_counters_ ABSL_GUARDED_BY(mu_);
  // Counter readings about once a second over the last minute.
  struct Sample {
    absl::Time time;
    std::array<double, 2> audio_seconds, session_compute_seconds;  // By TrafficClass.
    double compute_seconds = 0;                                     // Model calls, all traffic.
  };
  std::deque<Sample> samples_ ABSL_GUARDED_BY(mu_);
  int active_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_METRICS_H_
