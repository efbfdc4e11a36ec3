// Admission by measured capacity: whether one more live session fits on the
// device before the running ones fall behind.
//
// LoadMeter adds up the model time the worker spends per traffic class over
// a sliding window (the busy share: 1 = the device never rests).
// LiveAdmission turns that into a decision. It learns what one live session
// costs from the busy share and the live sessions that were open for the
// whole window (whose load the window shows in full): busy share / their
// number, an overestimate while younger sessions add part of theirs. It
// admits a new live session while (open live sessions + 1) x that cost stays
// within the limit, so a burst of new sessions is priced before their load
// shows. The cost is measured, not assumed, so it holds for any model,
// device, batching and mix of profiles the server sees (a mix is priced at
// its average); until a session has been open for a whole window nothing is
// known and only --max_sessions bounds admission. Batch (Generate) sessions
// are not priced: they yield to live ones.
//
// Thread-safe; both classes take explicit times, so tests drive them.
#ifndef PERSONA_CORE_ENGINE_ADMISSION_H_
#define PERSONA_CORE_ENGINE_ADMISSION_H_

#include <array>
#include <deque>
#include <set>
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
};

class LiveAdmission {
 public:
  // `window`: the LoadMeter's, whose readings Admit is given (a session open
  // this long shows its whole load).
  LiveAdmission(const AdmissionOptions& options, absl::Duration window) : options_(options), window_(window) {}

  // A live session opened at `now`; closed (`opened_at` as given to OnOpened).
  void OnOpened(absl::Time now);
  void OnClosed(absl::Time opened_at);
  // OK when a live session may open now; RESOURCE_EXHAUSTED saying what the
  // load is otherwise. `live_busy` is the meter's live busy share now; each
  // call refines the learnt cost.
  absl::Status Admit(double live_busy, absl::Time now);
  // What one live session costs, as learnt so far (0: not yet known).
  double cost_per_session() const;

 private:
  const AdmissionOptions options_;
  const absl::Duration window_;
  mutable absl::Mutex mu_;
  std::multiset<absl::Time> opened_ ABSL_GUARDED_BY(mu_);  // Open live sessions' start times.
  double cost_per_session_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_ADMISSION_H_
