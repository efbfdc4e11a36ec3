#include "core/engine/window_cost.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/audio/features.h"
#include "core/util/status_macros.h"

namespace persona::engine {
namespace {

// `count` steady-state windows of silence in `profile`: what a running
// stream of it submits, but for the values (which cost nothing extra).
std::vector<model::WindowRequest> SilentWindows(const model::GestureModel& model, const StreamProfile& profile,
                                                int count) {
  const int frames = profile.plan.window_frames;
  model::WindowRequest window;
  window.decoding = profile.decoding;
  window.audio_features.assign(static_cast<size_t>(frames) * audio::kFrameFeatureDims, 0.0f);
  if (model.needs_mel()) {
    window.mel_frames.assign(
        static_cast<size_t>(frames) * audio::kMelFrameRateHz / audio::kMotionFrameRateHz * audio::kNumMels, 0.0f);
  }
  for (auto& tokens : window.locked_tokens) tokens.assign(profile.plan.locked_prefix_tokens(), 0);
  std::vector<model::WindowRequest> windows(count, window);
  for (int i = 0; i < count; ++i) windows[i].seed = static_cast<uint64_t>(i) + 1;
  return windows;
}

absl::StatusOr<double> TimeCall(model::GestureModel& model, const std::vector<model::WindowRequest>& windows) {
  const absl::Time start = absl::Now();
  PERSONA_RETURN_IF_ERROR(model.GenerateWindows(windows, nullptr).status());
  return absl::ToDoubleSeconds(absl::Now() - start);
}

}  // namespace

absl::StatusOr<WindowCostModel> WindowCostModel::Measure(model::GestureModel& model,
                                                         absl::Span<const StreamProfile> profiles,
                                                         int max_batch_size, absl::Duration budget_per_profile) {
  if (profiles.empty() || max_batch_size < 1) return absl::InvalidArgumentError("no profiles or batch size < 1");
  const double budget = absl::ToDoubleSeconds(budget_per_profile);
  std::vector<Curve> curves;
  bool warm = false;
  for (const StreamProfile& profile : profiles) {
    const auto annotate = [&](const absl::Status& status) {
      return Annotate(status, absl::StrCat("measuring window costs, profile ", profile.name()));
    };
    if (!warm) {
      // The first call of a process pays for allocation and thread start-up.
      if (absl::StatusOr<double> seconds = TimeCall(model, SilentWindows(model, profile, 1)); !seconds.ok()) {
        return annotate(seconds.status());
      }
      warm = true;
    }
    Curve curve{profile.decoding.steps, {}};
    double spent = 0;
    for (int windows = 1;; windows = std::min(2 * windows, max_batch_size)) {
      const std::vector<model::WindowRequest> batch = SilentWindows(model, profile, windows);
      double fastest = 0;
      for (int repeat = 0; repeat < 2; ++repeat) {
        absl::StatusOr<double> seconds = TimeCall(model, batch);
        if (!seconds.ok()) return annotate(seconds.status());
        spent += *seconds;
        fastest = repeat == 0 ? *seconds : std::min(fastest, *seconds);
        if (spent + *seconds > budget) break;  // A second try would pass the budget.
      }
      curve.points.emplace_back(windows, fastest);
      // Twice the windows take up to twice as long, twice.
      if (windows == max_batch_size || spent + 4 * fastest > budget) break;
    }
    curves.push_back(std::move(curve));
  }
  return FromCurves(std::move(curves), max_batch_size);
}

absl::StatusOr<WindowCostModel> WindowCostModel::FromCurves(std::vector<Curve> curves, int max_batch_size) {
  if (curves.empty() || max_batch_size < 1) return absl::InvalidArgumentError("no cost curves or batch size < 1");
  for (const Curve& curve : curves) {
    if (curve.points.empty()) return absl::InvalidArgumentError(absl::StrCat("cost curve of ", curve.steps, " steps is empty"));
    for (size_t i = 0; i < curve.points.size(); ++i) {
      if (curve.points[i].first < 1 || curve.points[i].second < 0 ||
          (i > 0 && curve.points[i].first <= curve.points[i - 1].first)) {
        return absl::InvalidArgumentError(
            absl::StrCat("cost curve of ", curve.steps, " steps: point ", i, " is not a later batch size with a time >= 0"));
      }
    }
  }
  std::sort(curves.begin(), curves.end(), [](const Curve& a, const Curve& b) { return a.steps < b.steps; });
  return WindowCostModel(std::move(curves), max_batch_size);
}

const WindowCostModel::Curve& WindowCostModel::CurveFor(int steps) const {
  for (const Curve& curve : curves_) {
    if (curve.steps >= steps) return curve;
  }
  return curves_.back();
}

double WindowCostModel::CallSeconds(int steps, int windows) const {
  const auto& points = CurveFor(steps).points;
  if (points.size() == 1 || windows >= points.back().first) {
    return points.back().second * windows / points.back().first;
  }
  // The segment holding `windows` (below the first point: the first one).
  size_t i = 1;
  while (points[i].first < windows) ++i;
  const auto& [n0, t0] = points[i - 1];
  const auto& [n1, t1] = points[i];
  return std::max(0.0, t0 + (t1 - t0) * (windows - n0) / static_cast<double>(n1 - n0));
}

double WindowCostModel::StreamShare(const StreamProfile& profile) const {
  const double windows_per_second = static_cast<double>(audio::kMotionFrameRateHz) / profile.plan.hop_frames;
  return windows_per_second * CallSeconds(profile.decoding.steps, max_batch_size_) / max_batch_size_;
}

}  // namespace persona::engine
