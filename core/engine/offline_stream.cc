#include "core/engine/offline_stream.h"

#include <memory>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "core/util/status_macros.h"

namespace persona::engine {
namespace {

// Pushed 0.5 s at a time, as a fast client would.
constexpr size_t kChunkSamples = audio::kSampleRateHz / 2;

// Counts the sinks' wake-ups (capacity regained, stream done) so the
// pushing thread can wait for any of them. Thread-safe.
class Wakeups {
 public:
  void Signal() {
    absl::MutexLock lock(&mu_);
    ++count_;
  }
  int64_t count() const {
    absl::MutexLock lock(&mu_);
    return count_;
  }
  // Blocks until the count exceeds `seen`.
  void AwaitAfter(int64_t seen) const {
    absl::MutexLock lock(&mu_);
    auto passed = [this, seen]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return count_ > seen; };
    mu_.Await(absl::Condition(&passed));
  }

 private:
  mutable absl::Mutex mu_;
  int64_t count_ ABSL_GUARDED_BY(mu_) = 0;
};

// Collects one stream's frames. Thread-safe: the worker calls it, the
// pushing thread reads it.
class CollectingSink : public FrameSink {
 public:
  explicit CollectingSink(std::shared_ptr<Wakeups> wakeups) : wakeups_(std::move(wakeups)) {}

  void OnFrames(std::vector<OutputFrame> frames) override {
    absl::MutexLock lock(&mu_);
    frames_.insert(frames_.end(), frames.begin(), frames.end());
  }
  void OnFinished(const SessionSummary&) override { Finish(absl::OkStatus()); }
  void OnError(const absl::Status& status) override { Finish(status); }
  void OnAudioCapacity() override {
    {
      absl::MutexLock lock(&mu_);
      ++capacity_signals_;
    }
    wakeups_->Signal();
  }

  int64_t capacity_signals() const {
    absl::MutexLock lock(&mu_);
    return capacity_signals_;
  }
  bool done() const {
    absl::MutexLock lock(&mu_);
    return done_;
  }
  absl::StatusOr<std::vector<OutputFrame>> AwaitFrames() {
    absl::MutexLock lock(&mu_);
    mu_.Await(absl::Condition(&done_));
    if (!status_.ok()) return status_;
    return std::move(frames_);
  }

 private:
  void Finish(const absl::Status& status) {
    {
      absl::MutexLock lock(&mu_);
      status_ = status;
      done_ = true;
    }
    wakeups_->Signal();
  }

  // Shared: the worker's last call may still be signalling when the caller
  // has seen the stream end and returned.
  const std::shared_ptr<Wakeups> wakeups_;
  mutable absl::Mutex mu_;
  std::vector<OutputFrame> frames_ ABSL_GUARDED_BY(mu_);
  absl::Status status_ ABSL_GUARDED_BY(mu_);
  bool done_ ABSL_GUARDED_BY(mu_) = false;
  int64_t capacity_signals_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace

absl::StatusOr<std::vector<std::vector<OutputFrame>>> RunOfflineStreams(Engine& engine,
                                                                        const std::vector<OfflineStream>& streams) {
  struct Running {
    std::shared_ptr<CollectingSink> sink;
    std::shared_ptr<Session> session;
    size_t pushed = 0;
    bool ended = false;
    bool paused = false;
    int64_t capacity_seen = 0;  // The sink's capacity signals when it paused.
  };
  auto wakeups = std::make_shared<Wakeups>();
  std::vector<Running> running(streams.size());
  for (size_t i = 0; i < streams.size(); ++i) {
    SessionOptions options;
    options.audio.sample_rate_hz = audio::kSampleRateHz;
    options.audio.encoding = audio::PcmEncoding::kF32le;
    options.speaker_index = streams[i].speaker_index;
    options.style_references = streams[i].style_references;
    options.profile = streams[i].profile;
    options.seed = streams[i].seed;
    // Whole signals as fast as the model goes: batch work, not a live
    // stream (admission by live capacity would refuse it).
    options.traffic = TrafficClass::kBatch;
    running[i].sink = std::make_shared<CollectingSink>(wakeups);
    PERSONA_ASSIGN_OR_RETURN(running[i].session, engine.OpenSession(std::move(options), running[i].sink));
    if (!streams[i].words.empty()) PERSONA_RETURN_IF_ERROR(running[i].session->AddWords(streams[i].words));
  }
  // Round-robin pushes, so the streams' windows meet in the worker's
  // batches; a paused stream waits for its sink's capacity signal.
  for (;;) {
    const int64_t seen = wakeups->count();
    bool open = false, pushed = false;
    for (size_t i = 0; i < streams.size(); ++i) {
      Running& r = running[i];
      if (r.ended) continue;
      if (r.sink->done()) {  // Failed early: nothing more to push.
        r.ended = true;
        continue;
      }
      open = true;
      if (r.paused && r.sink->capacity_signals() == r.capacity_seen) continue;
      r.paused = false;
      pushed = true;
      const std::vector<float>& samples = streams[i].samples_16k;
      if (r.pushed == samples.size()) {
        PERSONA_RETURN_IF_ERROR(r.session->EndOfAudio());
        r.ended = true;
        continue;
      }
      const size_t count = std::min(kChunkSamples, samples.size() - r.pushed);
      r.capacity_seen = r.sink->capacity_signals();
      PERSONA_RETURN_IF_ERROR(r.session->PushSamples(absl::MakeConstSpan(samples.data() + r.pushed, count), &r.paused));
      r.pushed += count;
    }
    if (!open) break;
    if (!pushed) wakeups->AwaitAfter(seen);
  }
  std::vector<std::vector<OutputFrame>> frames;
  absl::Status first_error;
  for (Running& r : running) {
    absl::StatusOr<std::vector<OutputFrame>> result = r.sink->AwaitFrames();
    if (!result.ok() && first_error.ok()) first_error = result.status();
    frames.push_back(result.ok() ? std::move(*result) : std::vector<OutputFrame>());
  }
  if (!first_error.ok()) return first_error;
  return frames;
}

}  // namespace persona::engine
