// Admission by measured capacity: whether one more live session fits on the
// device before the running ones fall behind.
//
// LoadMeter adds up the model time the worker spends per traffic class over
// a sliding window (the busy share: 1 = the device never rests).
// LiveAdmission turns that into a decision: from a period in which the
// number of live sessions stayed the same for a whole window, it learns what
// one live session costs (busy share / sessions), and admits a new live
// session while (sessions + 1) x that cost stays within the limit. The cost
// is learnt, not assumed, so it holds for any model, device and mix of
// profiles the server sees (a mix is priced at its average); until the first
// steady window nothing is known and only --max_sessions bounds admission.
// Batch (Generate) sessions are not priced: they yield to live ones.
//
// Thread-safe; both classes take explicit times, so tests drive them.
#ifndef PERSONA_CORE_ENGINE_ADMISSION_H_
#define PERSONA_CORE_ENGINE_ADMISSION_H_

#include <array>
#include <deque>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/engine/engine_observer.h"

namespace persona::engine {

class LoadMeter {
 public:
  explicit LoadMeter(absl::Duration window) : window_(window) {}

  // A model call of `traffic` windows ended at `end`, taking `seconds`.
  void AddCall(TrafficClass traffic, absl::Time end, double seconds);
  // Share of [now - window, now] spent in `traffic`'s calls (0..1). Calls
  // straddling the window's start count in full: a slight overestimate.
  double BusyShare(TrafficClass traffic, absl::Time now) const;
  absl::Duration window() const { return window_; }

 private:
  struct Call {
    absl::Time end;
    double seconds;
    TrafficClass traffic;
  };
  const absl::Duration window_;
  mutable absl::Mutex mu_;
  mutable std::deque<Call> calls_ ABSL_GUARDED_BY(mu_);
};

struct AdmissionOptions {
  // The live busy share the live sessions may reach together; 0 turns
  // admission by capacity off (only --max_sessions then bounds it).
  double max_live_busy_share = 0.8;
  // How long the live session count must hold for a cost measurement.
  absl::Duration steady_window = absl::Seconds(10);
};

class LiveAdmission {
 public:
  explicit LiveAdmission(const AdmissionOptions& options) : options_(options) {}

  // The live session count changed to `sessions` at `now`.
  void OnLiveSessions(int sessions, absl::Time now);
  // OK when a live session may open now; RESOURCE_EXHAUSTED saying what the
  // load is otherwise. `live_busy` is the meter's live busy share now (a
  // steady window's reading refines the learnt cost).
  absl::Status Admit(double live_busy, absl::Time now);
  // What one live session costs, as learnt so far (0: not yet known).
  double cost_per_session() const;

 private:
  void LearnLocked(double live_busy, absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const AdmissionOptions options_;
  mutable absl::Mutex mu_;
  int sessions_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Time sessions_since_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  double cost_per_session_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_ADMISSION_H_
