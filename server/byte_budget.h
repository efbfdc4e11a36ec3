// ByteBudget: a server-wide bound on bytes held by many streams at once
// (Generate's buffered uploads), so concurrent uploads that are each within
// their own limit cannot exhaust the process's memory together. Thread-safe.
#ifndef PERSONA_SERVER_BYTE_BUDGET_H_
#define PERSONA_SERVER_BYTE_BUDGET_H_

#include <atomic>
#include <cstdint>

namespace persona::server {

class ByteBudget {
 public:
  explicit ByteBudget(int64_t capacity_bytes) : capacity_bytes_(capacity_bytes) {}

  // Takes `bytes` from the budget; false (nothing taken) when they do not fit.
  bool TryReserve(int64_t bytes) {
    int64_t used = used_bytes_.load(std::memory_order_relaxed);
    do {
      if (used + bytes > capacity_bytes_) return false;
    } while (!used_bytes_.compare_exchange_weak(used, used + bytes, std::memory_order_relaxed));
    return true;
  }
  // Gives back bytes an earlier TryReserve took.
  void Release(int64_t bytes) { used_bytes_.fetch_sub(bytes, std::memory_order_relaxed); }

  int64_t capacity_bytes() const { return capacity_bytes_; }
  int64_t used_bytes() const { return used_bytes_.load(std::memory_order_relaxed); }

 private:
  const int64_t capacity_bytes_;
  std::atomic<int64_t> used_bytes_{0};
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_BYTE_BUDGET_H_
