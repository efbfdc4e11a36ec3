// Admission by measured capacity: whether one more live session fits on the
// device before the running ones fall behind.
//
// LoadMeter adds up, per traffic class over a sliding window, the model time
// the worker spends and the audio those calls cover: their real-time factor
// (model seconds per audio second) at the load of the moment, batching gains
// included. A live stream delivers one second of audio per second, so it
// keeps the device busy a real-time factor's share of the time.
// LiveAdmission turns that into a decision: it admits a new live session
// while the live busy share the meter measured, plus what it does not show
// yet of the sessions opened within its window (a session opened `age` ago:
// 1 - age / window of its price) and the new one, priced at the live
// real-time factor, stays within the limit. With no live session open one
// is always admitted. So the
// sessions that have run are charged what they cost, batching gains
// included (the device's load grows slower than the session count), and a
// burst of new sessions is priced before its load shows. Both figures are
// measured, not assumed, so they hold for any model, device and mix of
// profiles the server sees (a mix is priced at its average); until live
// windows have run nothing is known and only --max_sessions bounds
// admission. Batch (Generate) sessions are not priced: they yield to live
// ones.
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

  // A model call of `traffic` windows covering `audio_seconds` of their
  // streams ended at `end`, taking `seconds`.
  void AddCall(TrafficClass traffic, absl::Time end, double seconds, double audio_seconds);
  // Other work for `traffic` (a style-encoding slice): busy time, but no
  // part of the real-time factor, which prices a stream's windows.
  void AddOtherWork(TrafficClass traffic, absl::Time end, double seconds);
  // Share of [now - window, now] spent in `traffic`'s calls (0..1). Calls
  // straddling the window's start count in full: a slight overestimate.
  double BusyShare(TrafficClass traffic, absl::Time now) const;
  // Model seconds per audio second of `traffic`'s window calls in the
  // window; 0 when none ran.
  double RealtimeFactor(TrafficClass traffic, absl::Time now) const;
  absl::Duration window() const { return window_; }

 private:
  struct Call {
    absl::Time end;
    double seconds;
    double audio_seconds;  // Negative: not a window call.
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
  // `window`: the LoadMeter's, whose readings Admit is given.
  LiveAdmission(const AdmissionOptions& options, absl::Duration window) : options_(options), window_(window) {}

  // A live session opened at `now`; closed (`opened_at` as given to OnOpened).
  void OnOpened(absl::Time now);
  void OnClosed(absl::Time opened_at);
  // The meter's live readings now: its busy share and real-time factor.
  struct LiveLoad {
    double busy_share = 0;
    double realtime_factor = 0;  // 0: no live window in the window (the last known is kept).
  };
  // OK when a live session may open now; RESOURCE_EXHAUSTED saying what the
  // load is otherwise.
  absl::Status Admit(const LiveLoad& load, absl::Time now);
  // What one new live session costs, the share of the device (0: not yet known).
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
