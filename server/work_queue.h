// A fixed set of threads running submitted tasks in order from a bounded
// FIFO: for work too slow for a gRPC callback thread (a style reference to
// parse and retarget: ~70 ms for a 4 MB BVH), which callbacks must never do.
#ifndef PERSONA_SERVER_WORK_QUEUE_H_
#define PERSONA_SERVER_WORK_QUEUE_H_

#include <cstddef>
#include <deque>
#include <functional>
#include <thread>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace persona::server {

// Thread-safe. Tasks submitted before Stop() all run; the destructor stops.
class BoundedWorkQueue {
 public:
  BoundedWorkQueue(int threads, size_t max_queued) : max_queued_(max_queued) {
    for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Run(); });
  }
  ~BoundedWorkQueue() { Stop(); }
  BoundedWorkQueue(const BoundedWorkQueue&) = delete;
  BoundedWorkQueue& operator=(const BoundedWorkQueue&) = delete;

  // Queues `task`; false (and `task` dropped) when max_queued tasks already
  // wait or the queue has stopped.
  bool TrySubmit(std::function<void()> task) {
    absl::MutexLock lock(&mu_);
    if (stopping_ || queue_.size() >= max_queued_) return false;
    queue_.push_back(std::move(task));
    return true;
  }

  // Runs what is queued, then joins the threads. Idempotent.
  void Stop() {
    {
      absl::MutexLock lock(&mu_);
      stopping_ = true;
    }
    for (std::thread& thread : threads_) {
      if (thread.joinable()) thread.join();
    }
  }

  size_t max_queued() const { return max_queued_; }

 private:
  void Run() {
    while (true) {
      std::function<void()> task;
      {
        absl::MutexLock lock(&mu_);
        mu_.Await(absl::Condition(this, &BoundedWorkQueue::HasTaskOrStopping));
        if (queue_.empty()) return;  // Stopping, and nothing left.
        task = std::move(queue_.front());
        queue_.pop_front();
      }
      task();
    }
  }

  bool HasTaskOrStopping() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stopping_ || !queue_.empty(); }

  const size_t max_queued_;
  absl::Mutex mu_;
  std::deque<std::function<void()>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_WORK_QUEUE_H_
