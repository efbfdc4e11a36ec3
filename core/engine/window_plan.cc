#include "core/engine/window_plan.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {

absl::Status WindowPlan::Validate() const {
  auto fail = [](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat("window plan: ", what));
  };
  if (window_frames <= 0 || hop_frames <= 0 || hop_frames > window_frames) {
    return fail("need 0 < hop_frames <= window_frames");
  }
  if (window_frames % downsample != 0 || hop_frames % downsample != 0) {
    return fail("window and hop must be whole tokens");
  }
  if (crossfade_frames < 0 || crossfade_frames > window_frames - hop_frames) {
    return fail("crossfade_frames must be in [0, window_frames - hop_frames]");
  }
  if (preroll_frames < 0 || preroll_frames > window_frames - hop_frames) {
    return fail("preroll_frames must be in [0, window_frames - hop_frames]");
  }
  if (!(handover_decay_frames >= 0)) return fail("handover_decay_frames must be >= 0");
  if (handover_decay_frames > 0 && (crossfade_frames != 0 || window_frames - hop_frames < 2)) {
    // The offset is taken from the two frames before the new ones, which
    // the new window must cover, and it replaces the crossfade.
    return fail("a handover offset needs crossfade_frames 0 and window_frames - hop_frames >= 2");
  }
  // The delayed body frames, and the two before them a handover offset
  // reads, must lie inside the window.
  if (body_delay_frames < 0 ||
      (body_delay_frames > 0 && body_delay_frames > window_frames - hop_frames - crossfade_frames - 2)) {
    return fail("body_delay_frames must be in [0, window_frames - hop_frames - crossfade_frames - 2]");
  }
  if (redecoded_tokens < 0 || redecoded_tokens > (window_frames - hop_frames) / downsample) {
    return fail("redecoded_tokens must be in [0, (window_frames - hop_frames) / downsample]");
  }
  return absl::OkStatus();
}

int64_t WindowPlan::ContributionBegin(int64_t k) const {
  if (k == 0) return std::max<int64_t>(0, WindowStart(0));
  return WindowStart(k) + window_frames - hop_frames - crossfade_frames;
}

int64_t WindowPlan::WindowCount(int64_t total_frames) const {
  // Smallest K >= 1 with WindowEnd(K - 1) >= total_frames.
  const int64_t needed = total_frames - window_frames + preroll_frames;
  if (needed <= 0) return 1;
  return (needed + hop_frames - 1) / hop_frames + 1;
}

double WindowPlan::Envelope(int64_t k, int64_t t) const {
  const int64_t begin = ContributionBegin(k);
  return ShiftedHann(t - begin, WindowEnd(k) - begin);
}

double WindowPlan::AlgorithmicLatencySeconds() const {
  // The oldest frame of a burst waits for the window that makes it final:
  // final after window k are frames < FinalAfterWindow(k), and window k
  // needs audio up to WindowEnd(k). Worst case over a period.
  int64_t worst = 0;
  for (int64_t k = 1; k < 4; ++k) {
    const int64_t oldest = FinalAfterWindow(k - 1);  // First frame not final before window k.
    worst = std::max(worst, WindowEnd(k) - oldest);
  }
  return static_cast<double>(worst) / motion::kFrameRateHz;
}

WindowPlan QualityPlan() { return WindowPlan{128, 96, 32, 0, 4}; }

WindowPlan LowLatencyPlan() { return WindowPlan{128, 16, 12, 112, 4}; }

// The last overlapping token decoded again, the body 16 frames (0.53 s)
// behind the face, and tau 2 frames: the offset is 41 % of its start after
// a hop (4 frames), 9 % after two. On the held-out tails, with every
// overlapping token locked, the motion was small (L1 diversity 3.5 against
// the quality profile's 6.1, FGD 7063 against 2737): each token was drawn
// alone at the window's end. Decoding the last one again beside the new
// one doubled its size (5.4, FGD 3344); then the body needs 16 frames of
// right context (12: joins 1.27x elsewhere, 16: 1.06) and two re-decoded
// tokens twitch (wrists' 3-8 Hz share 6.8 %); docs/performance.md, "The
// live profile".
WindowPlan LivePlan() {
  WindowPlan plan{128, 4, 0, 124, 4, 2.0};
  plan.body_delay_frames = 16;
  plan.redecoded_tokens = 1;
  return plan;
}

double HandoverOffset(double d0, double v0, double decay_frames, int64_t n) {
  const double x = static_cast<double>(n);
  return (d0 + (v0 + d0 / decay_frames) * x) * std::exp(-x / decay_frames);
}

double ShiftedHann(int64_t n, int64_t length) {
  return 0.5 * (1.0 - std::cos(2.0 * M_PI * static_cast<double>(n + 1) / static_cast<double>(length + 1)));
}

}  // namespace persona::engine
