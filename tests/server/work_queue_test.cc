#include "server/work_queue.h"

#include <gtest/gtest.h>

#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"

namespace persona::server {
namespace {

TEST(BoundedWorkQueueTest, RefusesTasksBeyondItsBoundAndRunsTheRestInOrder) {
  BoundedWorkQueue queue(1, 2);
  absl::Notification started, release;
  absl::Mutex mu;
  std::vector<int> ran;
  ASSERT_TRUE(queue.TrySubmit([&] {
    started.Notify();
    release.WaitForNotification();
  }));
  started.WaitForNotification();  // The thread is busy; the queue is empty.
  auto record = [&](int id) {
    return [&, id] {
      absl::MutexLock lock(&mu);
      ran.push_back(id);
    };
  };
  EXPECT_TRUE(queue.TrySubmit(record(1)));
  EXPECT_TRUE(queue.TrySubmit(record(2)));
  EXPECT_FALSE(queue.TrySubmit(record(3))) << "two tasks already wait";
  release.Notify();
  queue.Stop();  // Runs what is queued before joining.
  EXPECT_EQ(ran, (std::vector<int>{1, 2}));
  EXPECT_FALSE(queue.TrySubmit(record(4))) << "a stopped queue takes nothing";
}

}  // namespace
}  // namespace persona::server
