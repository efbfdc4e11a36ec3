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
      stream_resumes_(Counter(*registry_, "persona_stream_resumes_total",
                              "Streams continued from a resume token after a dropped connection.")),
      compute_seconds_(Counter(*registry_, "persona_compute_seconds_total", "Model time spent, in seconds.")),
      window_compute_(Histogram(*registry_, "persona_window_compute_seconds", "Wall time of one model call.",
                                {0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1, 2.5})),
      queue_wait_(Histogram(*registry_, "persona_queue_wait_seconds",
                            "Per window: queued to the start of its model call.",
                            {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1})),
      batch_size_(Histogram(*registry_, "persona_batch_size", "Windows per model call.",
                            {1, 2, 4, 8, 16, 32, 64})),
      queue_depth_(Gauge(*registry_, "persona_queue_depth", "Windows waiting for the inference worker.")),
      model_busy_ratio_(Gauge(*registry_, "persona_model_busy_ratio",
                              "Share of the last minute the inference worker spent in model calls (1 = saturated).")),
      live_streams_share_(Gauge(*registry_, "persona_live_streams_share",
                                "Share of the device's throughput the open live streams need, as admission prices "
                                "them (new ones are refused past --max_live_busy_share).")),
      draining_(Gauge(*registry_, "persona_draining", "1 while draining after SIGTERM.")) {
  // Live streams and batch (Generate) jobs apart: dashboards show live latency.
  auto& audio = BuildCounter().Name("persona_audio_seconds_total").Help("Audio received, in seconds, by traffic.")
                    .Register(*registry_);
  auto& session_compute = BuildCounter()
                              .Name("persona_session_compute_seconds_total")
                              .Help("Model time charged to sessions' windows, in seconds, by traffic.")
                              .Register(*registry_);
  auto& first_frame = BuildHistogram()
                          .Name("persona_first_frame_latency_seconds")
                          .Help("First audio received to first frame delivered, per session, by traffic and profile.")
                          .Register(*registry_);
  auto& lag = BuildHistogram()
                  .Name("persona_audio_to_frame_lag_seconds")
                  .Help("Per frame: arrival of the audio completing it to its delivery, by traffic and profile.")
                  .Register(*registry_);
  auto& realtime = BuildGauge()
                       .Name("persona_realtime_factor")
                       .Help("Model seconds per audio second of the traffic's sessions over the last minute.")
                       .Register(*registry_);
  for (engine::TrafficClass traffic : engine::kTrafficClasses) {
    const int i = static_cast<int>(traffic);
    const prometheus::Labels labels = {{"traffic", engine::TrafficClassName(traffic)}};
    audio_seconds_[i] = &audio.Add(labels);
    session_compute_seconds_[i] = &session_compute.Add(labels);
    for (int k = 0; k < engine::kNumProfileKinds; ++k) {
      const prometheus::Labels by_profile = {{"traffic", engine::TrafficClassName(traffic)},
                                             {"profile", std::string(engine::ProfileName(engine::ProfileKind(k)))}};
      first_frame_latency_[i][k] = &first_frame.Add(by_profile, Buckets{0.1, 0.25, 0.5, 1, 2, 3, 4, 5, 7.5, 10});
      lag_[i][k] = &lag.Add(by_profile, Buckets{0.05, 0.1, 0.2, 0.25, 0.5, 0.75, 1, 2, 3, 4, 5, 8, 12, 20});
    }
    realtime_factor_[i] = &realtime.Add(labels);
  }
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
void ServerMetrics::OnFrameLag(engine::TrafficClass traffic, engine::ProfileKind profile, double lag_seconds) {
  lag_[static_cast<int>(traffic)][static_cast<int>(profile)]->Observe(lag_seconds);
}
void ServerMetrics::OnFirstFrame(engine::TrafficClass traffic, engine::ProfileKind profile, double latency_seconds) {
  first_frame_latency_[static_cast<int>(traffic)][static_cast<int>(profile)]->Observe(latency_seconds);
}
void ServerMetrics::OnAudioReceived(engine::TrafficClass traffic, double seconds) {
  audio_seconds_[static_cast<int>(traffic)]->Increment(seconds);
}
void ServerMetrics::OnWindowCompute(engine::TrafficClass traffic, double compute_seconds) {
  session_compute_seconds_[static_cast<int>(traffic)]->Increment(compute_seconds);
}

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
  Sample sample{now, {}, {}, compute_seconds_.Value()};
  for (int i = 0; i < 2; ++i) {
    sample.audio_seconds[i] = audio_seconds_[i]->Value();
    sample.session_compute_seconds[i] = session_compute_seconds_[i]->Value();
  }
  absl::MutexLock lock(&mu_);
  samples_.push_back(sample);
  while (samples_.size() > 2 && samples_.front().time < now - absl::Minutes(1)) samples_.pop_front();
  const Sample& oldest = samples_.front();
  for (int i = 0; i < 2; ++i) {
    const double audio_delta = sample.audio_seconds[i] - oldest.audio_seconds[i];
    realtime_factor_[i]->Set(
        audio_delta > 1e-6 ? (sample.session_compute_seconds[i] - oldest.session_compute_seconds[i]) / audio_delta : 0.0);
  }
  // Unlike the real-time factor (which falls as sessions pile up audio the
  // model has not reached), the busy share rises with load until 1.
  const double wall = absl::ToDoubleSeconds(now - oldest.time);
  model_busy_ratio_.Set(wall > 0.5 ? std::min(1.0, (sample.compute_seconds - oldest.compute_seconds) / wall) : 0.0);
}

}  // namespace persona::server
