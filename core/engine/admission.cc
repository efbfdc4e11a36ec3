#include "core/engine/admission.h"

#include <algorithm>

#include "absl/strings/str_format.h"

namespace persona::engine {

void CostMeter::AddCall(TrafficClass traffic, absl::Time end, double seconds, double expected_seconds) {
  absl::MutexLock lock(&mu_);
  calls_.push_back({end, seconds, expected_seconds, traffic});
  while (!calls_.empty() && calls_.front().end < end - window_) calls_.pop_front();
}

double CostMeter::CostRatio(TrafficClass traffic, absl::Time now, int min_calls) const {
  absl::MutexLock lock(&mu_);
  while (!calls_.empty() && calls_.front().end < now - window_) calls_.pop_front();
  double seconds = 0, expected = 0;
  int calls = 0;
  for (const Call& call : calls_) {
    if (call.traffic != traffic || call.expected_seconds <= 0) continue;
    seconds += call.seconds;
    expected += call.expected_seconds;
    ++calls;
  }
  return calls >= min_calls && expected > 0 ? seconds / expected : 0.0;
}

absl::Status LiveAdmission::Admit(double share, double cost_ratio) const {
  absl::MutexLock lock(&mu_);
  // With no live stream open the device can always take one: a price, however
  // high, must never lock live streams out for good.
  if (open_streams_ == 0 || options_.max_live_busy_share <= 0) return absl::OkStatus();
  const double scale = cost_ratio > 0 ? cost_ratio : 1.0;
  const double predicted = scale * (open_share_ + share);
  if (predicted <= options_.max_live_busy_share) return absl::OkStatus();
  return absl::ResourceExhaustedError(absl::StrFormat(
      "no capacity for another live stream: %d live streams need about %.0f%% of the model's throughput, one more "
      "(%.1f%%) would pass the %.0f%% limit and every stream would fall behind; try another server",
      open_streams_, 100 * scale * open_share_, 100 * scale * share, 100 * options_.max_live_busy_share));
}

void LiveAdmission::OnOpened(double share) {
  absl::MutexLock lock(&mu_);
  ++open_streams_;
  open_share_ += share;
}

void LiveAdmission::OnClosed(double share) {
  absl::MutexLock lock(&mu_);
  --open_streams_;
  // Exactly 0 once all are closed, whatever the rounding of the sums.
  open_share_ = open_streams_ == 0 ? 0.0 : std::max(0.0, open_share_ - share);
}

int LiveAdmission::open_streams() const {
  absl::MutexLock lock(&mu_);
  return open_streams_;
}

double LiveAdmission::open_share() const {
  absl::MutexLock lock(&mu_);
  return open_share_;
}

}  // namespace persona::engine
