// WindowCostModel: what a model call of n windows costs on this device, per
// decoding-step count, measured when the engine starts. Admission prices
// live streams from it (admission.h): batching spreads a call's fixed cost
// over its windows, so a stream's cost depends on the load, and the price
// that says how many streams fit is the one at saturation, c(B) / B per
// window with B the worker's max_batch_size.
//
// Measure times calls of 1, 2, 4, ... windows of silence for each built-in
// profile (the steady-state window: its locked prefix full), each twice,
// keeping the faster, after one warm-up call. It stops doubling before a
// profile's calls would pass its time budget, so a large model on a slow
// device measures fewer points (and a single point prices a window at
// c(1): no batching gain assumed) rather than delaying startup: about 1 s a
// profile for the default model here.
//
// Immutable once built; thread-safe.
#ifndef PERSONA_CORE_ENGINE_WINDOW_COST_H_
#define PERSONA_CORE_ENGINE_WINDOW_COST_H_

#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "core/engine/profile.h"
#include "core/model/gesture_model.h"

namespace persona::engine {

class WindowCostModel {
 public:
  // The calls measured for one step count: (windows, seconds), ascending in
  // windows, at least one.
  struct Curve {
    int steps = 0;
    std::vector<std::pair<int, double>> points;
  };

  // Runs the calls on `model` (so on the calling thread, before any worker
  // owns it). The model's errors pass through, naming the profile.
  static absl::StatusOr<WindowCostModel> Measure(model::GestureModel& model, absl::Span<const StreamProfile> profiles,
                                                 int max_batch_size,
                                                 absl::Duration budget_per_profile = absl::Seconds(1));
  // From known curves (tests, persona-bench). INVALID_ARGUMENT for an empty
  // curve, windows not ascending or a negative time.
  static absl::StatusOr<WindowCostModel> FromCurves(std::vector<Curve> curves, int max_batch_size);

  // Expected seconds of a call of `windows` windows of `steps` decoding
  // steps: piecewise linear through the curve's points, and past the last
  // at its cost per window (no batching gain beyond what was measured: the
  // curve's slope is no guide, since one window and two divide the threads
  // differently). A step count not measured uses the nearest measured one
  // above it, else the largest.
  double CallSeconds(int steps, int windows) const;
  // The share of the device one stream of `profile` keeps busy at
  // saturation: c(B) / B for each of the windows a second of its audio
  // needs (30 / hop_frames).
  double StreamShare(const StreamProfile& profile) const;
  const std::vector<Curve>& curves() const { return curves_; }
  int max_batch_size() const { return max_batch_size_; }

 private:
  WindowCostModel(std::vector<Curve> curves, int max_batch_size)
      : curves_(std::move(curves)), max_batch_size_(max_batch_size) {}
  const Curve& CurveFor(int steps) const;

  std::vector<Curve> curves_;  // Ascending in steps.
  int max_batch_size_ = 1;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_WINDOW_COST_H_
