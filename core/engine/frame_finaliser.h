// FrameFinaliser: the output end of a session. It blends decoded windows
// by overlap-add, and once no later window can change a frame, post-
// processes it (FrameAssembler) and stamps its time code, in frame order.
// Retains at most one window of frames.
//
// Not thread-safe: owned by one Session and used under its lock.
#ifndef PERSONA_CORE_ENGINE_FRAME_FINALISER_H_
#define PERSONA_CORE_ENGINE_FRAME_FINALISER_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/types/span.h"

#include "core/engine/frame_assembler.h"
#include "core/engine/frame_sink.h"
#include "core/engine/overlap_add.h"
#include "core/engine/window_plan.h"

namespace persona::engine {

class FrameFinaliser {
 public:
  // `rest_pose`: as for FrameAssembler.
  FrameFinaliser(const WindowPlan& plan, std::vector<float> rest_pose);

  // Continues a stream (SessionCheckpoint) on a finaliser nothing was added
  // to yet: frames below `next_frame` were delivered, the next window added
  // is `next_window`, post-processing goes on from `assembler`, and a
  // handover offset from `handover_history` (handover_history()).
  absl::Status Resume(int64_t next_window, int64_t next_frame, const FrameAssemblerState& assembler,
                      absl::Span<const float> handover_history);
  FrameAssemblerState assembler_state() const { return assembler_.state(); }
  // The last final frames a handover offset continues (empty without one).
  std::vector<float> handover_history() const { return overlap_add_.handover_history(); }

  // Window k's decoded motion features (window_frames x kFrameFeatureDims);
  // windows in order 0, 1, 2, ...
  void AddWindow(int64_t k, absl::Span<const float> motion_features);
  // The frames below `limit` that are final (every added one with
  // `end_of_stream`), ready to send. `frame_rms(t)` is frame t's audio RMS,
  // which decides when the avatar settles in silence.
  std::vector<OutputFrame> PopFinal(int64_t limit, bool end_of_stream, absl::FunctionRef<float(int64_t)> frame_rms);
  // Frames popped so far.
  int64_t frames_emitted() const { return overlap_add_.next_frame(); }

  // Frees the blending buffers (the session closed).
  void Clear();
  size_t RetainedBytes() const;

 private:
  const WindowPlan plan_;
  OverlapAdd overlap_add_;
  FrameAssembler assembler_;
  std::vector<float> scratch_;
  std::vector<float> delayed_;  // A window with its body delayed (WindowPlan::body_delay_frames).
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_FRAME_FINALISER_H_
