// Admission by measured capacity: whether one more live stream fits on the
// device before the running ones fall behind.
//
// What a stream costs is measured, not assumed (WindowCostModel, measured
// when the engine starts): the share of the device one stream of a profile
// keeps busy once the device is saturated, when the worker's batches have
// grown to max_batch_size and each window costs c(B) / B. That is the
// marginal price of a stream: below saturation the worker runs smaller
// batches and looks busier than that, but it keeps up, and busy time then
// says nothing about how many more streams fit (eight live-profile streams
// keep this 2-core machine 98 % busy; sixteen still keep up). LiveAdmission
// adds up the open live streams' shares and the new one's, scales them by
// how much slower (or faster) the live calls run now than the calibration
// said (CostMeter: other threads on the cores, a shared device, or just a
// noisy calibration: prices measured at start vary by about 8 % from run to
// run here), and admits while that stays within max_live_busy_share. With no live
// stream open one is always admitted. Batch (Generate) sessions are not
// priced: they yield to live ones.
//
// Thread-safe; CostMeter takes explicit times, so tests drive it.
#ifndef PERSONA_CORE_ENGINE_ADMISSION_H_
#define PERSONA_CORE_ENGINE_ADMISSION_H_

#include <deque>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/engine/engine_observer.h"

namespace persona::engine {

// Over a sliding window, per traffic class: the model seconds the worker's
// window calls took against the seconds the calibration expected of them.
class CostMeter {
 public:
  explicit CostMeter(absl::Duration window) : window_(window) {}

  // A model call of `traffic` windows ended at `end`, taking `seconds`
  // where the calibration expected `expected_seconds` (0: not calibrated).
  void AddCall(TrafficClass traffic, absl::Time end, double seconds, double expected_seconds);
  // Seconds taken / seconds expected over the window's calibrated calls of
  // `traffic`; 0 with fewer than min_calls of them (too few to tell).
  double CostRatio(TrafficClass traffic, absl::Time now, int min_calls = 10) const;
  absl::Duration window() const { return window_; }

 private:
  struct Call {
    absl::Time end;
    double seconds;
    double expected_seconds;
    TrafficClass traffic;
  };
  const absl::Duration window_;
  mutable absl::Mutex mu_;
  mutable std::deque<Call> calls_ ABSL_GUARDED_BY(mu_);
};

struct AdmissionOptions {
  // The share of the device's throughput the live streams may need
  // together; 0 turns admission by capacity off (only --max_sessions then
  // bounds it, and the engine measures no costs). The server's default is
  // 0.65 (on a CPU the server's own threads share the cores with the model).
  double max_live_busy_share = 0;
  // How long measuring each profile's window costs may take at start
  // (WindowCostModel::Measure).
  absl::Duration calibration_budget_per_profile = absl::Seconds(1);
};

class LiveAdmission {
 public:
  explicit LiveAdmission(const AdmissionOptions& options) : options_(options) {}

  // OK when a live stream needing `share` of the device may open beside the
  // open ones, all scaled by `cost_ratio` (CostMeter; 0 = unknown, taken as
  // 1). RESOURCE_EXHAUSTED saying what the load is otherwise.
  absl::Status Admit(double share, double cost_ratio) const;
  // A live stream of `share` opened; closed (the share it opened with).
  void OnOpened(double share);
  void OnClosed(double share);
  int open_streams() const;
  double open_share() const;

 private:
  const AdmissionOptions options_;
  mutable absl::Mutex mu_;
  int open_streams_ ABSL_GUARDED_BY(mu_) = 0;
  double open_share_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_ADMISSION_H_
