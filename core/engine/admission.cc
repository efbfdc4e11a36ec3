#include "core/engine/admission.h"

#include <algorithm>
#include <iterator>

#include "absl/strings/str_format.h"

namespace persona::engine {

void LoadMeter::AddCall(TrafficClass traffic, absl::Time end, double seconds) {
  absl::MutexLock lock(&mu_);
  calls_.push_back({end, seconds, traffic});
  while (!calls_.empty() && calls_.front().end < end - window_) calls_.pop_front();
}

double LoadMeter::BusyShare(TrafficClass traffic, absl::Time now) const {
  absl::MutexLock lock(&mu_);
  while (!calls_.empty() && calls_.front().end < now - window_) calls_.pop_front();
  double busy = 0;
  for (const Call& call : calls_) busy += call.traffic == traffic ? call.seconds : 0.0;
  return std::min(1.0, busy / absl::ToDoubleSeconds(window_));
}

void LiveAdmission::OnOpened(absl::Time now) {
  absl::MutexLock lock(&mu_);
  opened_.insert(now);
}

void LiveAdmission::OnClosed(absl::Time opened_at) {
  absl::MutexLock lock(&mu_);
  if (auto it = opened_.find(opened_at); it != opened_.end()) opened_.erase(it);
}

absl::Status LiveAdmission::Admit(double live_busy, absl::Time now) {
  absl::MutexLock lock(&mu_);
  // The sessions whose whole load the window holds.
  const int settled = static_cast<int>(std::distance(opened_.begin(), opened_.upper_bound(now - window_)));
  if (settled > 0) {
    const double measured = live_busy / settled;
    cost_per_session_ = cost_per_session_ > 0 ? 0.5 * (cost_per_session_ + measured) : measured;
  }
  const int sessions = static_cast<int>(opened_.size());
  if (options_.max_live_busy_share <= 0 || cost_per_session_ <= 0) return absl::OkStatus();
  const double predicted = (sessions + 1) * cost_per_session_;
  if (predicted <= options_.max_live_busy_share) return absl::OkStatus();
  return absl::ResourceExhaustedError(absl::StrFormat(
      "no capacity for another live stream: %d live sessions keep the model about %.0f%% busy (%.1f%% each); one "
      "more would pass the %.0f%% limit and every stream would fall behind; try another server",
      sessions, 100 * sessions * cost_per_session_, 100 * cost_per_session_, 100 * options_.max_live_busy_share));
}

double LiveAdmission::cost_per_session() const {
  absl::MutexLock lock(&mu_);
  return cost_per_session_;
}

}  // namespace persona::engine
