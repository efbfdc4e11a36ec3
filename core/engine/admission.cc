#include "core/engine/admission.h"

#include <algorithm>

#include "absl/strings/str_format.h"

namespace persona::engine {

void LoadMeter::AddCall(TrafficClass traffic, absl::Time end, double seconds, double audio_seconds) {
  absl::MutexLock lock(&mu_);
  calls_.push_back({end, seconds, audio_seconds, traffic});
  while (!calls_.empty() && calls_.front().end < end - window_) calls_.pop_front();
}

void LoadMeter::AddOtherWork(TrafficClass traffic, absl::Time end, double seconds) {
  AddCall(traffic, end, seconds, -1.0);
}

double LoadMeter::BusyShare(TrafficClass traffic, absl::Time now) const {
  absl::MutexLock lock(&mu_);
  while (!calls_.empty() && calls_.front().end < now - window_) calls_.pop_front();
  double busy = 0;
  for (const Call& call : calls_) busy += call.traffic == traffic ? call.seconds : 0.0;
  return std::min(1.0, busy / absl::ToDoubleSeconds(window_));
}

double LoadMeter::RealtimeFactor(TrafficClass traffic, absl::Time now) const {
  absl::MutexLock lock(&mu_);
  while (!calls_.empty() && calls_.front().end < now - window_) calls_.pop_front();
  double seconds = 0, audio = 0;
  for (const Call& call : calls_) {
    if (call.traffic != traffic || call.audio_seconds < 0) continue;
    seconds += call.seconds;
    audio += call.audio_seconds;
  }
  return audio > 0 ? seconds / audio : 0.0;
}

void LiveAdmission::OnOpened(absl::Time now) {
  absl::MutexLock lock(&mu_);
  opened_.insert(now);
}

void LiveAdmission::OnClosed(absl::Time opened_at) {
  absl::MutexLock lock(&mu_);
  if (auto it = opened_.find(opened_at); it != opened_.end()) opened_.erase(it);
}

absl::Status LiveAdmission::Admit(const LiveLoad& load, absl::Time now) {
  absl::MutexLock lock(&mu_);
  if (load.realtime_factor > 0) cost_per_session_ = load.realtime_factor;
  // With no live stream open the device can always take one: a price learnt
  // earlier must never lock live streams out for good.
  if (opened_.empty() || options_.max_live_busy_share <= 0 || cost_per_session_ <= 0) return absl::OkStatus();
  // Sessions younger than the window have shown only part of their load:
  // charge them the rest (a session opened `age` ago, 1 - age / window).
  double unseen = 0;
  for (auto it = opened_.upper_bound(now - window_); it != opened_.end(); ++it) {
    unseen += std::clamp(1.0 - absl::ToDoubleSeconds(now - *it) / absl::ToDoubleSeconds(window_), 0.0, 1.0);
  }
  const double predicted = load.busy_share + (unseen + 1) * cost_per_session_;
  if (predicted <= options_.max_live_busy_share) return absl::OkStatus();
  return absl::ResourceExhaustedError(absl::StrFormat(
      "no capacity for another live stream: %d live sessions keep the model about %.0f%% busy, one more (%.1f%%) "
      "would pass the %.0f%% limit and every stream would fall behind; try another server",
      static_cast<int>(opened_.size()), 100 * (predicted - cost_per_session_), 100 * cost_per_session_,
      100 * options_.max_live_busy_share));
}

double LiveAdmission::cost_per_session() const {
  absl::MutexLock lock(&mu_);
  return cost_per_session_;
}

}  // namespace persona::engine
