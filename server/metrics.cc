#include "server/metrics.h"

#include "server/status_conversion.h"

namespace persona::server {
namespace {

using prometheus::BuildCounter;
using prometheus::BuildGauge;
using prometheus::BuildHistogram;
using Buckets = prometheus::Histogram::BucketBoundaries;

prometheus::Histogram& Histogram(prometheus::Registry& registry, const std::string& name, const std::string& help,
                                 const Buckets& buckets) {
  return BuildHistogram().Name(name).Help(help).Register(registry).Add({}, buckets);
}

prometheus::Gauge& Gauge(prometheus::Registry& registry, const std::string& name, const std::string& help) {
  return BuildGauge().Name(name).Help(help).Register(registry).Add({});
}

prometheus::Counter& Counter(prometheus::Registry& registry, const std::string& name, const std::string& help) {
  return BuildCounter().Name(name).Help(help).Register(registry).Add({});
}

}  // namespace

ServerMetrics::ServerMetrics(std::shared_ptr<prometheus::Registry> registry, const BuildInfo& build,
                             int max_sessions)
    : registry_(std::move(registry)),
      sessions_active_(Gauge(*registry_, "persona_sessions_active", "Streaming and batch sessions open now.")),
      sessions_total_(BuildCounter()
                          .Name("persona_sessions_total")
                          .Help("Sessions ended, by outcome.")
                          .Register(*registry_)),
      rpc_errors_(BuildCounter()
                      .Name("persona_rpc_errors_total")
                      .Help("RPCs finished with a non-OK status, by RPC and gRPC code.")
                      .Register(*registry_)),
      rpcs_total_(BuildCounter()
                      .Name("persona_rpcs_total")
                      .Help("Session RPCs finished, by RPC and gRPC code (OK included).")
                      .Register(*registry_)),
      frames_(Counter(*registry_, "persona_frames_total", "Motion frames delivered.")),
      audio_seconds_(Counter(*registry_, "persona_audio_seconds_total", "Audio received, in seconds.")),
      compute_seconds_(Counter(*registry_, "persona_compute_seconds_total", "Model time spent, in seconds.")),
      first_frame_latency_(Histogram(*registry_, "persona_first_frame_latency_seconds",
                                     "First audio received to first frame delivered, per session.",
                                     {0.1, 0.25, 0.5, 1, 2, 3, 4, 5, 7.5, 10})),
      lag_(Histogram(*registry_, "persona_audio_to_frame_lag_seconds",
                     "Per frame: arrival of the audio completing it to its delivery.",
                     {0.05, 0.1, 0.2, 0.5, 0.75, 1, 2, 3, 4, 5, 8})),
      window_compute_(Histogram(*registry_, "persona_window_compute_seconds", "Wall time of one model call.",
                                {0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1, 2.5})),
      queue_wait_(Histogram(*registry_, "persona_queue_wait_seconds",
                            "Per window: queued to the start of its model call.",
                            {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1})),
      batch_size_(Histogram(*registry_, "persona_batch_size", "Windows per model call.",
                            {1, 2, 4, 8, 16, 32, 64})),
      queue_depth_(Gauge(*registry_, "persona_queue_depth", "Windows waiting for the inference worker.")),
      realtime_factor_(Gauge(*registry_, "persona_realtime_factor",
                             "Compute seconds per audio second over the last minute.")),
      draining_(Gauge(*registry_, "persona_draining", "1 while draining after SIGTERM.")) {
  BuildGauge()
      .Name("persona_build_info")
      .Help("What this process runs.")
      .Register(*registry_)
      .Add({{"version", build.version}, {"model", build.model}, {"device", build.device},
            {"precision", build.precision}})
      .Set(1);
  Gauge(*registry_, "persona_sessions_max", "The --max_sessions limit.").Set(max_sessions);
  for (const char* outcome : {"completed", "cancelled", "failed"}) sessions_total_.Add({{"outcome", outcome}});
  absl::MutexLock lock(&mu_);
  for (const char* rpc : {"StreamGestures", "Generate"}) {
    for (int code = 0; code <= static_cast<int>(grpc::StatusCode::UNAUTHENTICATED); ++code) {
      const std::string name = GrpcCodeName(static_cast<grpc::StatusCode>(code));
      CountersLocked(rpc, name);
    }
  }
}

std::pair<prometheus::Counter*, prometheus::Counter*> ServerMetrics::CountersLocked(const std::string& rpc,
                                                                                   const std::string& code_name) {
  auto& slot = rpc_counters_[rpc + "/" + code_name];
  if (slot.first == nullptr) {
    slot.first = &rpcs_total_.Add({{"rpc", rpc}, {"code", code_name}});
    if (code_name != "OK") slot.second = &rpc_errors_.Add({{"rpc", rpc}, {"code", code_name}});
  }
  return slot;
}

void ServerMetrics::OnBatch(int batch_size, double compute_seconds) {
  batch_size_.Observe(batch_size);
  window_compute_.Observe(compute_seconds);
  compute_seconds_.Increment(compute_seconds);
}

void ServerMetrics::OnQueueWait(double seconds) { queue_wait_.Observe(seconds); }
void ServerMetrics::OnQueueDepth(int depth) { queue_depth_.Set(depth); }
void ServerMetrics::OnFramesEmitted(int64_t count) { frames_.Increment(static_cast<double>(count)); }
void ServerMetrics::OnFrameLag(double lag_seconds) { lag_.Observe(lag_seconds); }
void ServerMetrics::OnFirstFrame(double latency_seconds) { first_frame_latency_.Observe(latency_seconds); }
void ServerMetrics::OnAudioReceived(double seconds) { audio_seconds_.Increment(seconds); }

void ServerMetrics::OnActiveSessions(int count) {
  sessions_active_.Set(count);
  absl::MutexLock lock(&mu_);
  active_ = count;
}

int ServerMetrics::active_sessions() const {
  absl::MutexLock lock(&mu_);
  return active_;
}

void ServerMetrics::OnRpcFinished(const std::string& rpc, const std::string& code_name, bool opened_session) {
  if (opened_session) {
    // One outcome per status code, whatever the engine saw: a session that
    // generated every frame but whose reader stalled ended DEADLINE_EXCEEDED.
    const char* outcome = code_name == "OK" ? "completed" : code_name == "CANCELLED" ? "cancelled" : "failed";
    sessions_total_.Add({{"outcome", outcome}}).Increment();
  }
  std::pair<prometheus::Counter*, prometheus::Counter*> counters;
  {
    absl::MutexLock lock(&mu_);
    counters = CountersLocked(rpc, code_name);
  }
  counters.first->Increment();
  if (counters.second != nullptr) counters.second->Increment();
}

void ServerMetrics::SetDraining(bool draining) { draining_.Set(draining ? 1 : 0); }

void ServerMetrics::Tick(absl::Time now) {
  const double audio = audio_seconds_.Value(), compute = compute_seconds_.Value();
  absl::MutexLock lock(&mu_);
  samples_.emplace_back(now, audio, compute);
  while (samples_.size() > 2 && std::get<0>(samples_.front()) < now - absl::Minutes(1)) samples_.pop_front();
  const auto& [t0, audio0, compute0] = samples_.front();
  const double audio_delta = audio - audio0;
  realtime_factor_.Set(audio_delta > 1e-6 ? (compute - compute0) / audio_delta : 0.0);
}

}  // namespace persona::server
