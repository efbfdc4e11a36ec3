#include "core/engine/inference_worker.h"

#include <utility>

#include "absl/hash/hash.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

namespace persona::engine {
namespace {

// Live streams count as running for this long after their last window:
// longer than any built-in profile's hop (quality: 3.2 s).
constexpr absl::Duration kLiveActivityWindow = absl::Seconds(5);

}  // namespace

InferenceWorker::InferenceWorker(std::unique_ptr<model::GestureModel> model, const WorkerOptions& options,
                                 EngineObserver* observer, std::shared_ptr<const WindowCostModel> costs)
    : model_(std::move(model)),
      options_(options),
      observer_(observer),
      costs_(std::move(costs)),
      call_costs_(options.load_window),
      config_(model_->config()),
      device_(model_->device()),
      precision_(model_->precision()),
      fingerprint_(model_->fingerprint()),
      needs_mel_(model_->needs_mel()) {
  for (int s = 0; s < config_.num_speakers(); ++s) {
    speaker_betas_.push_back(model_->SpeakerBetas(s));
    rest_poses_.push_back(model_->RestPose(s));
  }
  thread_ = std::thread([this] { Run(); });
}

InferenceWorker::~InferenceWorker() { Stop(); }

void InferenceWorker::Stop() {
  std::deque<Job> abandoned;
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  if (!thread_.joinable()) return;
  thread_.join();
  {
    absl::MutexLock lock(&mu_);
    abandoned.swap(queue_);
  }
  const absl::Status stopped = absl::UnavailableError("inference worker stopped");
  for (Job& job : abandoned) {
    if (job.is_style) {
      job.style_done(stopped);
    } else {
      job.window_done(stopped, JobStats{});
    }
  }
}

absl::Status InferenceWorker::Enqueue(Job job) {
  job.enqueued = absl::Now();
  int depth = 0;
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return absl::UnavailableError("inference worker is stopping");
    if (static_cast<int>(queue_.size()) >= options_.max_queued_jobs) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "inference queue full (", options_.max_queued_jobs, " windows waiting); server overloaded"));
    }
    if (!job.is_style && job.traffic == TrafficClass::kLive) last_live_enqueued_ = job.enqueued;
    queue_.push_back(std::move(job));
    depth = static_cast<int>(queue_.size());
  }
  if (observer_ != nullptr) observer_->OnQueueDepth(depth);
  return absl::OkStatus();
}

absl::Status InferenceWorker::SubmitWindow(uint64_t owner, TrafficClass traffic, model::WindowRequest request,
                                           WindowCallback done) {
  Job job;
  job.owner = owner;
  job.traffic = traffic;
  job.request = std::move(request);
  job.window_done = std::move(done);
  return Enqueue(std::move(job));
}

absl::Status InferenceWorker::SubmitStyle(uint64_t owner, TrafficClass traffic,
                                          std::vector<model::StyleReference> references, StyleCallback done) {
  Job job;
  job.owner = owner;
  job.traffic = traffic;
  job.is_style = true;
  job.style_references = std::move(references);
  job.style_done = std::move(done);
  return Enqueue(std::move(job));
}

void InferenceWorker::CancelOwner(uint64_t owner) {
  int depth = 0;
  {
    absl::MutexLock lock(&mu_);
    for (auto it = queue_.begin(); it != queue_.end();) {
      it = it->owner == owner ? queue_.erase(it) : it + 1;
    }
    if (running_style_owner_ == owner) running_style_cancelled_ = true;
    depth = static_cast<int>(queue_.size());
  }
  if (observer_ != nullptr) observer_->OnQueueDepth(depth);
}

int InferenceWorker::queue_depth() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(queue_.size());
}

std::deque<InferenceWorker::Job>::iterator InferenceWorker::NextLocked(absl::Time now) {
  auto oldest_batch = queue_.end();
  for (auto it = queue_.begin(); it != queue_.end(); ++it) {
    if (it->traffic == TrafficClass::kLive || now - it->enqueued >= options_.max_batch_wait) {
      return it;
    }
    if (oldest_batch == queue_.end()) oldest_batch = it;
  }
  return oldest_batch;
}

int InferenceWorker::BatchLimitLocked(const BatchKey& key) const {
  const bool beside_live =
      key.traffic == TrafficClass::kBatch && absl::Now() - last_live_enqueued_ < kLiveActivityWindow;
  return beside_live ? std::min(options_.max_batch_size, options_.max_batch_size_beside_live) : options_.max_batch_size;
}

int InferenceWorker::CountBatchableLocked(const BatchKey& key) const {
  int count = 0;
  for (const Job& job : queue_) count += key.Matches(job) ? 1 : 0;
  return count;
}

void InferenceWorker::Run() {
  while (true) {
    std::vector<Job> batch;
    int depth = 0;
    {
      absl::MutexLock lock(&mu_);
      mu_.Await(absl::Condition(
          +[](InferenceWorker* w) ABSL_EXCLUSIVE_LOCKS_REQUIRED(w->mu_) { return w->stopping_ || !w->queue_.empty(); },
          this));
      if (stopping_) return;
      auto head = NextLocked(absl::Now());
      if (head->is_style) {
        running_style_owner_ = head->owner;
        running_style_cancelled_ = false;
        batch.push_back(std::move(*head));
        queue_.erase(head);
      } else {
        // Give other sessions of the head's class up to max_queue_delay
        // (from the head's arrival) to fill the batch; a live window that
        // arrives meanwhile becomes the head.
        const absl::Time deadline = head->enqueued + options_.max_queue_delay;
        mu_.AwaitWithDeadline(
            absl::Condition(
                +[](InferenceWorker* w) ABSL_EXCLUSIVE_LOCKS_REQUIRED(w->mu_) {
                  if (w->stopping_ || w->queue_.empty()) return true;
                  const auto next = w->NextLocked(absl::Now());
                  const BatchKey key(*next);
                  return next->is_style || w->CountBatchableLocked(key) >= w->BatchLimitLocked(key);
                },
                this),
            deadline);
        if (stopping_) return;
        // CancelOwner may have emptied the queue while we waited.
        if (queue_.empty()) continue;
        head = NextLocked(absl::Now());
        if (head->is_style) continue;
        batch = TakeBatchLocked(BatchKey(*head));
      }
      depth = static_cast<int>(queue_.size());
    }
    if (observer_ != nullptr) observer_->OnQueueDepth(depth);
    if (batch.front().is_style) {
      ServeStyle(std::move(batch.front()));
    } else {
      RunWindows(std::move(batch));
    }
  }
}

std::shared_ptr<const model::StyleCondition> InferenceWorker::CachedStyle(Job* job) {
  if (job->style_frames.empty()) {  // The key, on the job's first turn.
    // absl::Hash is seeded per process, so nobody can craft a collision
    // with another session's reference in advance.
    size_t hash = 0;
    for (const model::StyleReference& reference : job->style_references) {
      const motion::MotionClip& clip = reference.clip;
      hash = absl::HashOf(hash, clip.num_frames, clip.frame_rate_hz, clip.poses, clip.trans, clip.expressions,
                          clip.betas, reference.parts);
      job->style_frames.push_back(clip.num_frames);
    }
    job->style_hash = hash;
  }
  const size_t hash = job->style_hash;
  for (auto it = style_cache_.begin(); it != style_cache_.end(); ++it) {
    if (it->hash != hash || it->frames != job->style_frames) continue;
    CacheEntry hit = std::move(*it);
    style_cache_.erase(it);
    style_cache_.push_back(std::move(hit));
    return style_cache_.back().style;
  }
  return nullptr;
}

void InferenceWorker::ServeStyle(Job job) {
  auto finish = [&](absl::StatusOr<std::shared_ptr<const model::StyleCondition>> style) {
    {
      absl::MutexLock lock(&mu_);
      running_style_owner_ = 0;
    }
    job.style_done(std::move(style));
  };
  // Every turn: another session with the same clip may have finished it.
  if (options_.style_cache_entries > 0) {
    if (std::shared_ptr<const model::StyleCondition> cached = CachedStyle(&job)) return finish(std::move(cached));
  }
  if (job.style_encoding == nullptr) {
    absl::StatusOr<std::unique_ptr<model::StyleEncoding>> encoding = model_->BeginStyles(job.style_references);
    if (!encoding.ok()) return finish(encoding.status());
    job.style_encoding = *std::move(encoding);
    std::vector<model::StyleReference>().swap(job.style_references);  // The encoding has what it needs.
  }
  absl::StatusOr<bool> done = job.style_encoding->Advance(options_.style_slice_frames);
  absl::StatusOr<std::shared_ptr<const model::StyleCondition>> style;
  if (done.ok() && *done) style = job.style_encoding->Finish();
  if (!done.ok()) return finish(done.status());
  if (*done) {
    if (style.ok() && options_.style_cache_entries > 0 && CachedStyle(&job) == nullptr) {
      if (static_cast<int>(style_cache_.size()) >= options_.style_cache_entries) style_cache_.pop_front();
      style_cache_.push_back({job.style_hash, job.style_frames, *style});
    }
    return finish(std::move(style));
  }
  int depth = 0;
  {
    absl::MutexLock lock(&mu_);
    running_style_owner_ = 0;
    if (running_style_cancelled_ && !stopping_) return;  // Its session is gone.
    // While stopping, Stop() fails what is queued, this job too. It keeps
    // its first arrival time, so a batch job ages once, not per slice.
    queue_.push_back(std::move(job));
    depth = static_cast<int>(queue_.size());
  }
  if (observer_ != nullptr) observer_->OnQueueDepth(depth);
}

std::vector<InferenceWorker::Job> InferenceWorker::TakeBatchLocked(const BatchKey& key) {
  std::vector<Job> batch;
  const int limit = BatchLimitLocked(key);
  for (auto it = queue_.begin(); it != queue_.end() && static_cast<int>(batch.size()) < limit;) {
    if (key.Matches(*it)) {
      batch.push_back(std::move(*it));
      it = queue_.erase(it);
    } else {
      ++it;
    }
  }
  return batch;
}

void InferenceWorker::ServeLiveBetweenSteps() {
  std::vector<Job> batch;
  int depth = 0;
  {
    absl::MutexLock lock(&mu_);
    if (stopping_ || queue_.empty()) return;
    auto head = NextLocked(absl::Now());
    if (head->is_style || head->traffic != TrafficClass::kLive) return;
    batch = TakeBatchLocked(BatchKey(*head));
    depth = static_cast<int>(queue_.size());
  }
  if (observer_ != nullptr) observer_->OnQueueDepth(depth);
  const absl::Time start = absl::Now();
  RunWindows(std::move(batch));  // A live call: it pauses for nothing.
  between_steps_seconds_ += absl::ToDoubleSeconds(absl::Now() - start);
}

void InferenceWorker::RunWindows(std::vector<Job> jobs) {
  const absl::Time start = absl::Now();
  std::vector<model::WindowRequest> requests;
  requests.reserve(jobs.size());
  for (Job& job : jobs) requests.push_back(std::move(job.request));
  model::BatchTimings timings;
  const bool batch_call = jobs.front().traffic == TrafficClass::kBatch;
  if (batch_call) between_steps_seconds_ = 0;
  auto results = model_->GenerateWindows(
      requests, &timings,
      batch_call ? model::GestureModel::BetweenSteps([this] { ServeLiveBetweenSteps(); })
                 : model::GestureModel::BetweenSteps());
  const absl::Time end = absl::Now();
  // The live calls served between this call's steps were charged by their
  // own RunWindows; this call keeps only its own time.
  const double compute = absl::ToDoubleSeconds(end - start) - (batch_call ? between_steps_seconds_ : 0.0);
  const double expected =
      costs_ == nullptr ? 0.0
                        : costs_->CallSeconds(jobs.front().request.decoding.steps, static_cast<int>(jobs.size()));
  call_costs_.AddCall(jobs.front().traffic, end, compute, expected);  // A call serves one class.
  if (observer_ != nullptr) observer_->OnBatch(static_cast<int>(jobs.size()), compute);
  std::vector<absl::StatusOr<model::WindowResult>> outcomes;
  std::vector<JobStats> stats(jobs.size());
  for (size_t i = 0; i < jobs.size(); ++i) {
    stats[i].queue_seconds = absl::ToDoubleSeconds(start - jobs[i].enqueued);
    stats[i].compute_seconds = compute / static_cast<double>(jobs.size());
    stats[i].batch_size = static_cast<int>(jobs.size());
  }
  if (results.ok()) {
    for (model::WindowResult& result : *results) outcomes.push_back(std::move(result));
  } else if (jobs.size() == 1) {
    outcomes.push_back(results.status());
  } else {
    // One request's error (or a batch too big for the device) must not fail
    // the other sessions: each window runs again on its own and keeps its
    // own outcome (and is charged its share of the failed call plus its own).
    for (size_t i = 0; i < jobs.size(); ++i) {
      const absl::Time alone_start = absl::Now();
      auto alone = model_->GenerateWindows(absl::MakeConstSpan(&requests[i], 1), &timings);
      const double alone_compute = absl::ToDoubleSeconds(absl::Now() - alone_start);
      if (observer_ != nullptr) observer_->OnBatch(1, alone_compute);
      stats[i].compute_seconds += alone_compute;
      stats[i].batch_size = 1;
      if (alone.ok()) {
        outcomes.push_back(std::move(alone->front()));
      } else {
        outcomes.push_back(alone.status());
      }
    }
  }
  for (size_t i = 0; i < jobs.size(); ++i) {
    if (observer_ != nullptr) observer_->OnQueueWait(stats[i].queue_seconds);
    jobs[i].window_done(std::move(outcomes[i]), stats[i]);
  }
}

}  // namespace persona::engine
