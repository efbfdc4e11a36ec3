// InferenceWorker: the one thread that owns a device's GestureModel. Sessions
// submit window jobs (and, once per session, a style-encoding job); the
// worker batches ready windows from many sessions into one model call,
// bounded by max_batch_size and max_queue_delay. Live windows go first: the
// next call serves the oldest live window (and the live windows batchable
// with it) whenever one is queued, and batch (Generate) windows otherwise,
// so a Generate job only ever delays a live stream by one decoding step of
// the call it may be in: a batch call serves the live windows that arrive
// during it between its steps (GestureModel::GenerateWindows'
// between_steps; live and batch windows never share a call, and while live
// streams run a batch call holds max_batch_size_beside_live windows). Within a class,
// arrival order: no session starves its class, since each session has at
// most one window queued at a time. A batch window older than
// max_batch_wait is served as if it were live, so batch work keeps moving
// under any live load.
//
// The job queue is bounded: a submit beyond max_queued_jobs returns
// RESOURCE_EXHAUSTED instead of growing (the Engine keeps the bound at least
// its session limit, so through it the bound is never reached). Callbacks run on the worker thread
// after the model call, outside the worker's lock (except those of jobs still
// queued at destruction, which get UNAVAILABLE on the destroying thread).
//
// Thread-safe: Submit*, CancelOwner and the getters may be called from any
// thread; the model is touched only by the worker thread.
#ifndef PERSONA_CORE_ENGINE_INFERENCE_WORKER_H_
#define PERSONA_CORE_ENGINE_INFERENCE_WORKER_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/engine/admission.h"
#include "core/engine/engine_observer.h"
#include "core/engine/window_cost.h"
#include "core/model/gesture_model.h"

namespace persona::engine {

struct WorkerOptions {
  int max_batch_size = 16;                              // Windows per model call.
  absl::Duration max_queue_delay = absl::Milliseconds(5);  // Wait for a fuller batch.
  int max_queued_jobs = 256;                            // Then RESOURCE_EXHAUSTED.
  // Encoded style references kept for reuse, by content (the same avatar
  // clip for many sessions is encoded once; a 2-minute clip costs the paper
  // preset about 0.6 s of the worker). 0 = no cache.
  int style_cache_entries = 16;
  // A style reference is encoded this many frames at a time, each slice a
  // turn of its own in the queue: other sessions' windows are served
  // between slices (a slice of the paper preset is about 0.1 s, like a
  // window).
  int style_slice_frames = 480;
  // A queued batch window this old is served in turn with the live ones.
  absl::Duration max_batch_wait = absl::Seconds(10);
  // While live streams are running (a live window queued in the last 5 s,
  // more than the quality profile's 3.2 s hop), batch calls take at most
  // this many windows: a batch call of one window runs on the worker's
  // thread alone, so it can serve arriving live windows between its steps
  // (a split call of several runs on the intra-op pool and cannot).
  int max_batch_size_beside_live = 1;
  // The window over which the live calls' cost against the calibration is
  // measured (admission).
  absl::Duration load_window = absl::Seconds(10);
};

// What the worker reports with each finished window.
struct JobStats {
  double queue_seconds = 0;    // Submit -> start of the model call.
  double compute_seconds = 0;  // This job's share of the model call.
  int batch_size = 0;
};


using WindowCallback = std::function<void(absl::StatusOr<model::WindowResult>, const JobStats&)>;
using StyleCallback =
    std::function<void(absl::StatusOr<std::shared_ptr<const model::StyleCondition>>)>;

class InferenceWorker {
 public:
  // Starts the worker thread. `observer` may be null and must outlive this.
  // `costs` (may be null: nothing calibrated) is what each call is expected
  // to take; the worker measures its calls against it (CostRatio).
  InferenceWorker(std::unique_ptr<model::GestureModel> model, const WorkerOptions& options,
                  EngineObserver* observer, std::shared_ptr<const WindowCostModel> costs = nullptr);
  InferenceWorker(const InferenceWorker&) = delete;
  InferenceWorker& operator=(const InferenceWorker&) = delete;
  // Stop()s if not yet stopped.
  ~InferenceWorker();

  // Stops the thread (joined on return); jobs still queued get UNAVAILABLE
  // and later submits UNAVAILABLE. Idempotent. Never from a callback (the
  // worker thread cannot join itself).
  void Stop();

  // Queues a window of session `owner`. RESOURCE_EXHAUSTED when the queue is
  // full, UNAVAILABLE when stopping; the callback is then never called.
  absl::Status SubmitWindow(uint64_t owner, TrafficClass traffic, model::WindowRequest request, WindowCallback done);
  // A style encoding is scheduled in its session's class, like its windows.
  absl::Status SubmitStyle(uint64_t owner, TrafficClass traffic, std::vector<model::StyleReference> references,
                           StyleCallback done);

  // Drops `owner`'s queued jobs without calling their callbacks. A job already
  // in the model still calls back (the owner ignores it).
  void CancelOwner(uint64_t owner);

  int queue_depth() const;
  // Over the last load_window: how much longer `traffic`'s window calls took
  // than the calibration expected (0: nothing calibrated, or too few calls).
  double CostRatio(TrafficClass traffic) const { return call_costs_.CostRatio(traffic, absl::Now()); }
  const model::ModelConfig& model_config() const { return config_; }
  std::string device() const { return device_; }
  std::string precision() const { return precision_; }
  std::string model_fingerprint() const { return fingerprint_; }
  bool needs_mel() const { return needs_mel_; }
  // `index` must be a valid speaker index (sessions are validated first).
  const std::vector<float>& speaker_betas(int index) const { return speaker_betas_[index]; }
  const std::vector<float>& rest_pose(int index) const { return rest_poses_[index]; }

 private:
  struct Job {
    uint64_t owner = 0;
    bool is_style = false;
    TrafficClass traffic = TrafficClass::kLive;
    model::WindowRequest request;
    std::vector<model::StyleReference> style_references;  // Until encoding starts.
    std::unique_ptr<model::StyleEncoding> style_encoding;  // Once started.
    size_t style_hash = 0;                                 // The cache key: content hash
    std::vector<int> style_frames;                         // and clip lengths.
    WindowCallback window_done;
    StyleCallback style_done;
    absl::Time enqueued;
  };

  absl::Status Enqueue(Job job);
  void Run();
  // One turn of a style job: the cached encoding (looked up every turn: a
  // session sharing the clip may have finished it meanwhile), or the next
  // slice of its encoding, after which it goes back to the end of the queue
  // unless done (or its owner was cancelled meanwhile).
  void ServeStyle(Job job);
  // Runs a batch of window jobs through the model and calls them back; a
  // batch call serves waiting live windows between its steps.
  void RunWindows(std::vector<Job> jobs);
  // Between a batch call's steps: the live windows queued now, batched as
  // the main loop would (without waiting for more), run and called back.
  void ServeLiveBetweenSteps();
  // The cached encoding of `job`'s references (its key computed on the
  // first call), or null.
  std::shared_ptr<const model::StyleCondition> CachedStyle(Job* job);
  // The job the next call serves: the oldest live job (window or style
  // encoding) or batch job past max_batch_wait, else the oldest batch job;
  // end() when the queue is empty.
  std::deque<Job>::iterator NextLocked(absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // What windows may share a model call: one traffic class (live windows
  // never wait behind a batch call) and one step count. The model decodes
  // windows of any settings in one call, each on its own schedule, but the
  // call returns when its longest window is done: a low-latency window (4
  // steps) batched with quality ones (18) would wait for their steps.
  // Other settings mix freely.
  struct BatchKey {
    TrafficClass traffic;
    int steps;
    explicit BatchKey(const Job& head) : traffic(head.traffic), steps(head.request.decoding.steps) {}
    bool Matches(const Job& job) const {
      return !job.is_style && job.traffic == traffic && job.request.decoding.steps == steps;
    }
  };
  int CountBatchableLocked(const BatchKey& key) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Windows one call of `key` may take (fewer for batch beside live), which
  // is also what waiting for a fuller batch waits for.
  int BatchLimitLocked(const BatchKey& key) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Moves the queued windows of `key` into a batch, oldest first, up to
  // BatchLimitLocked.
  std::vector<Job> TakeBatchLocked(const BatchKey& key) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::unique_ptr<model::GestureModel> model_;
  const WorkerOptions options_;
  EngineObserver* const observer_;
  const std::shared_ptr<const WindowCostModel> costs_;  // May be null.
  CostMeter call_costs_;  // Its own lock.
  const model::ModelConfig config_;
  const std::string device_;
  const std::string precision_;
  const std::string fingerprint_;
  const bool needs_mel_;
  std::vector<std::vector<float>> speaker_betas_;
  std::vector<std::vector<float>> rest_poses_;

  // Worker thread only: (content hash, frames) -> encoding, newest last.
  struct CacheEntry {
    size_t hash = 0;
    std::vector<int> frames;
    std::shared_ptr<const model::StyleCondition> style;
  };
  std::deque<CacheEntry> style_cache_;
  // Worker thread only: model time spent on live calls between the steps of
  // the batch call in progress (not the batch call's own).
  double between_steps_seconds_ = 0;

  mutable absl::Mutex mu_;
  std::deque<Job> queue_ ABSL_GUARDED_BY(mu_);
  absl::Time last_live_enqueued_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  // The owner of the style job the worker is running (0: none), and whether
  // CancelOwner named it meanwhile: its next slice is then dropped.
  uint64_t running_style_owner_ ABSL_GUARDED_BY(mu_) = 0;
  bool running_style_cancelled_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_INFERENCE_WORKER_H_
