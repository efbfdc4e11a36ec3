#include "tools/bench/sessions_bench.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "core/audio/audio_file.h"
#include "core/audio/features.h"
#include "core/engine/engine.h"
#include "core/model/torch_gesture_model.h"
#include "core/model/torch_runtime.h"
#include "core/util/status_macros.h"
#include "tools/bench/bench_report.h"

namespace persona::bench {
namespace {

// Records when each frame arrives.
class TimingSink : public engine::FrameSink {
 public:
  void OnFrames(std::vector<engine::OutputFrame> frames) override {
    const absl::Time now = absl::Now();
    absl::MutexLock lock(&mu_);
    for (const auto& frame : frames) arrivals_.push_back({frame.index, now});
  }
  void OnFinished(const engine::SessionSummary& summary) override {
    absl::MutexLock lock(&mu_);
    summary_ = summary;
    done_.Notify();
  }
  void OnError(const absl::Status& status) override {
    absl::MutexLock lock(&mu_);
    error_ = status;
    done_.Notify();
  }
  bool Wait(absl::Duration timeout) { return done_.WaitForNotificationWithTimeout(timeout); }
  std::vector<std::pair<int64_t, absl::Time>> arrivals() const {
    absl::MutexLock lock(&mu_);
    return arrivals_;
  }
  absl::Status error() const {
    absl::MutexLock lock(&mu_);
    return error_;
  }
  engine::SessionSummary summary() const {
    absl::MutexLock lock(&mu_);
    return summary_;
  }

 private:
  mutable absl::Mutex mu_;
  std::vector<std::pair<int64_t, absl::Time>> arrivals_;
  engine::SessionSummary summary_;
  absl::Status error_;
  absl::Notification done_;
};

// Batch sizes the worker used.
class BatchObserver : public engine::EngineObserver {
 public:
  void OnBatch(int batch_size, double compute_seconds) override {
    absl::MutexLock lock(&mu_);
    ++batches_;
    windows_ += batch_size;
    compute_ += compute_seconds;
  }
  void Reset() {
    absl::MutexLock lock(&mu_);
    batches_ = windows_ = 0;
    compute_ = 0;
  }
  double mean_batch() const {
    absl::MutexLock lock(&mu_);
    return batches_ > 0 ? static_cast<double>(windows_) / batches_ : 0;
  }
  double compute() const {
    absl::MutexLock lock(&mu_);
    return compute_;
  }

 private:
  mutable absl::Mutex mu_;
  int64_t batches_ = 0, windows_ = 0;
  double compute_ = 0;
};

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const double rank = q * static_cast<double>(values.size() - 1);
  const size_t low = static_cast<size_t>(rank);
  const size_t high = std::min(low + 1, values.size() - 1);
  return values[low] + (rank - static_cast<double>(low)) * (values[high] - values[low]);
}

struct RunResult {
  int sessions = 0;
  bool completed = false;
  double p50 = 0, p95 = 0, p99 = 0, max = 0;
  double first_frame_p50 = 0;
  double mean_batch = 0;
  double compute_utilisation = 0;  // Model time / wall time.
  bool real_time = false;
};

absl::StatusOr<RunResult> RunOnce(engine::Engine& engine, BatchObserver& observer, int sessions,
                                  const SessionsBenchOptions& options, const std::vector<float>& audio) {
  PERSONA_ASSIGN_OR_RETURN(engine::StreamProfile profile, engine.Profile(options.profile));
  const int64_t chunk_samples = audio::kSampleRateHz * options.chunk_ms / 1000;
  const int64_t total = static_cast<int64_t>(audio.size());
  const int64_t chunks = (total + chunk_samples - 1) / chunk_samples;
  const std::string bytes(reinterpret_cast<const char*>(audio.data()), audio.size() * sizeof(float));

  std::vector<std::shared_ptr<TimingSink>> sinks;
  std::vector<std::shared_ptr<engine::Session>> open;
  for (int s = 0; s < sessions; ++s) {
    engine::SessionOptions session;
    session.audio = engine::AudioFormat{16000, audio::PcmEncoding::kF32le, 1};
    session.profile = profile;
    session.seed = static_cast<uint64_t>(s);
    sinks.push_back(std::make_shared<TimingSink>());
    PERSONA_ASSIGN_OR_RETURN(auto opened, engine.OpenSession(session, sinks.back()));
    open.push_back(opened);
  }
  observer.Reset();
  // Clients start spread over one hop, as unrelated meetings would.
  const absl::Time start = absl::Now() + absl::Milliseconds(50);
  const double hop_seconds = profile.plan.hop_frames / 30.0;
  std::vector<absl::Time> offsets(sessions);
  for (int s = 0; s < sessions; ++s) offsets[s] = start + absl::Seconds(hop_seconds * s / sessions);
  // push_times[s][c]: when chunk c of session s was sent.
  std::vector<std::vector<absl::Time>> push_times(sessions, std::vector<absl::Time>(chunks));
  std::vector<int64_t> next_chunk(sessions, 0);
  while (true) {
    int earliest = -1;
    absl::Time when = absl::InfiniteFuture();
    for (int s = 0; s < sessions; ++s) {
      if (next_chunk[s] >= chunks) continue;
      const absl::Time due =
          offsets[s] + absl::Seconds(static_cast<double>((next_chunk[s] + 1) * chunk_samples) / audio::kSampleRateHz);
      if (due < when) {
        when = due;
        earliest = s;
      }
    }
    if (earliest < 0) break;
    absl::SleepFor(when - absl::Now());
    const int64_t c = next_chunk[earliest]++;
    const int64_t first = c * chunk_samples, count = std::min(chunk_samples, total - first);
    bool pause = false;
    push_times[earliest][c] = absl::Now();
    PERSONA_RETURN_IF_ERROR(open[earliest]->PushAudio(absl::string_view(bytes).substr(first * 4, count * 4), &pause));
    if (next_chunk[earliest] == chunks) PERSONA_RETURN_IF_ERROR(open[earliest]->EndOfAudio());
  }
  RunResult result;
  result.sessions = sessions;
  result.completed = true;
  std::vector<double> lags, first_frames;
  const double audio_seconds = static_cast<double>(total) / audio::kSampleRateHz;
  for (int s = 0; s < sessions; ++s) {
    if (!sinks[s]->Wait(absl::Seconds(60 + 4 * audio_seconds))) {
      result.completed = false;
      continue;
    }
    if (!sinks[s]->error().ok()) return sinks[s]->error();
    for (const auto& [index, arrived] : sinks[s]->arrivals()) {
      const int64_t end_sample = std::min(audio::MotionFrameStartSample(index + 1), total);
      const int64_t chunk = std::max<int64_t>(0, (end_sample - 1) / chunk_samples);
      lags.push_back(absl::ToDoubleSeconds(arrived - push_times[s][chunk]));
    }
    first_frames.push_back(sinks[s]->summary().first_frame_latency_seconds);
  }
  const double wall = absl::ToDoubleSeconds(absl::Now() - start);
  result.p50 = Quantile(lags, 0.5);
  result.p95 = Quantile(lags, 0.95);
  result.p99 = Quantile(lags, 0.99);
  result.max = Quantile(lags, 1.0);
  result.first_frame_p50 = Quantile(first_frames, 0.5);
  result.mean_batch = observer.mean_batch();
  result.compute_utilisation = observer.compute() / wall;
  // Keeping up: no frame waits more than the plan's own latency plus a
  // second of compute; a falling-behind engine grows the lag without bound.
  result.real_time = result.completed && result.p99 <= profile.plan.AlgorithmicLatencySeconds() + 1.0;
  return result;
}

}  // namespace

absl::Status RunSessionsBench(const SessionsBenchOptions& options) {
  PERSONA_RETURN_IF_ERROR(model::ConfigureTorchRuntime(options.threads, options.blas_threads));
  model::ModelLoadOptions load;
  load.precision = options.precision;
  load.device = options.device;
  std::unique_ptr<model::GestureModel> gesture_model;
  if (!options.model_dir.empty()) {
    PERSONA_ASSIGN_OR_RETURN(gesture_model, model::LoadGestureModel(options.model_dir, load));
  } else {
    PERSONA_ASSIGN_OR_RETURN(model::ModelConfig config, model::PresetConfig(options.preset));
    PERSONA_ASSIGN_OR_RETURN(gesture_model, model::CreateRandomGestureModel(config, 1, load));
  }
  const std::string audio_path =
      options.audio_path.empty() ? std::string(PERSONA_SOURCE_DIR) + "/models/samples/sample_utterance.flac"
                                 : options.audio_path;
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> utterance, audio::LoadMono16k(audio_path));
  std::vector<float> audio;
  const size_t wanted = static_cast<size_t>(options.seconds * audio::kSampleRateHz);
  while (audio.size() < wanted) {
    audio.insert(audio.end(), utterance.begin(), utterance.begin() + std::min(utterance.size(), wanted - audio.size()));
  }

  BatchObserver observer;
  engine::EngineOptions engine_options;
  engine_options.max_sessions = std::max(options.sessions, 1);
  engine_options.worker.max_batch_size = options.max_batch_size;
  engine_options.worker.max_queue_delay = absl::Microseconds(options.max_queue_delay_ms * 1000);
  engine_options.worker.max_queued_jobs = 4 * engine_options.max_sessions;
  // The benchmark measures the raw capacity: no admission in its way.
  engine_options.admission.max_live_busy_share = 0;
  PERSONA_ASSIGN_OR_RETURN(auto engine, engine::Engine::Create(std::move(gesture_model), engine_options, &observer));

  std::vector<int> counts;
  if (options.sweep) {
    for (int n : {1, 2, 4, 8, 12, 16, 24, 32, 40, 48, 64, 96, 128}) {
      if (n <= options.sessions) counts.push_back(n);
    }
  } else {
    counts.push_back(options.sessions);
  }
  BenchReport report("sessions");
  report.Add("profile", options.profile);
  report.Add("model", engine->model_config().name);
  report.Add("precision", engine->precision());
  report.Add("audio_seconds_per_session", options.seconds);
  report.Add("max_batch_size", options.max_batch_size);
  report.Add("threads", model::GetTorchRuntimeInfo().intra_op_threads);
  report.Add("omp_wait_policy_passive", model::GetTorchRuntimeInfo().omp_wait_policy_passive);
  int largest_real_time = 0;
  nlohmann::json runs = nlohmann::json::array();
  for (int n : counts) {
    PERSONA_ASSIGN_OR_RETURN(RunResult r, RunOnce(*engine, observer, n, options, audio));
    std::fprintf(stderr,
                 "%3d sessions: lag p50 %.3f s p95 %.3f s p99 %.3f s max %.3f s, first frame p50 %.2f s, "
                 "mean batch %.1f, model busy %.0f%%, %s\n",
                 n, r.p50, r.p95, r.p99, r.max, r.first_frame_p50, r.mean_batch, 100 * r.compute_utilisation,
                 r.real_time ? "real time" : "FALLS BEHIND");
    runs.push_back({{"sessions", n},
                    {"lag_p50_seconds", r.p50},
                    {"lag_p95_seconds", r.p95},
                    {"lag_p99_seconds", r.p99},
                    {"lag_max_seconds", r.max},
                    {"first_frame_p50_seconds", r.first_frame_p50},
                    {"mean_batch", r.mean_batch},
                    {"model_busy_fraction", r.compute_utilisation},
                    {"real_time", r.real_time}});
    if (r.real_time) largest_real_time = n;
    if (!r.real_time && options.sweep) break;
  }
  report.Add("runs", runs);
  report.Add("largest_real_time_sessions", largest_real_time);
  report.Print(options.json);
  return absl::OkStatus();
}

}  // namespace persona::bench
