// OverlapAdd: blends consecutive decoded windows into final frames with the
// WindowPlan's normalised shifted-Hann envelopes (paper eq. for m_t), keeping
// only the frames not yet final (at most one window), so memory is bounded
// whatever the stream length. With a handover offset (WindowPlan::
// handover_decay_frames) it also keeps the last two final frames, which the
// next window's offset continues.
//
// Not thread-safe; owned by one Session and used under its lock.
#ifndef PERSONA_CORE_ENGINE_OVERLAP_ADD_H_
#define PERSONA_CORE_ENGINE_OVERLAP_ADD_H_

#include <cstdint>
#include <deque>
#include <vector>

#include "absl/types/span.h"
#include "core/engine/window_plan.h"

namespace persona::engine {

class OverlapAdd {
 public:
  // A handover offset moves the first `handover_dims` of the `dims` values
  // (all when negative): the engine's body, not its face, whose speech-
  // driven frames agree across windows by themselves.
  OverlapAdd(const WindowPlan& plan, int dims, int handover_dims = -1);
  // Continues a stream whose frames below `next_frame` were popped: the next
  // window added is `next_window`, and it contributes only from next_frame
  // on (a resumed session replays the window before the first it missed).
  // `history`: the final frames right before next_frame (handover_history()
  // of the original, oldest first), for a plan with a handover offset.
  OverlapAdd(const WindowPlan& plan, int dims, int handover_dims, int64_t next_window, int64_t next_frame,
             absl::Span<const float> history = {});

  // Adds window k's decoded frames (window_frames x dims, frame WindowStart(k)
  // first). Windows must arrive in order 0, 1, 2, ...
  void AddWindow(int64_t k, absl::Span<const float> frames);

  // Moves the frames that are final and below `limit` (exclusive) into
  // `out` (dims values each) and returns how many. With `end_of_stream`, every
  // added frame below `limit` is final.
  int64_t PopFinal(int64_t limit, bool end_of_stream, std::vector<float>* out);

  int64_t next_frame() const { return next_frame_; }
  size_t retained_frames() const { return weights_.size(); }
  // The last (up to two) popped frames, oldest first, dims values each;
  // empty without a handover offset.
  std::vector<float> handover_history() const;

 private:
  WindowPlan plan_;
  int dims_;
  int handover_dims_;
  int64_t next_frame_ = 0;        // First frame not yet popped.
  int64_t windows_added_ = 0;
  std::deque<std::vector<double>> sums_;  // Frames next_frame_, next_frame_ + 1, ...
  std::deque<double> weights_;
  std::deque<std::vector<double>> history_;  // Frames next_frame_ - history_.size(), ...
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_OVERLAP_ADD_H_
