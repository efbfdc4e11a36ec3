#include "core/engine/frame_finaliser.h"

#include <algorithm>
#include <utility>

#include "core/audio/features.h"
#include "core/motion/smplx_layout.h"
#include "core/util/status_macros.h"

namespace persona::engine {

FrameFinaliser::FrameFinaliser(const WindowPlan& plan, std::vector<float> rest_pose)
    : plan_(plan),
      overlap_add_(plan, motion::kFrameFeatureDims, motion::kFaceOffset),
      assembler_(PostprocessOptions{}, std::move(rest_pose)) {}

absl::Status FrameFinaliser::Resume(int64_t next_window, int64_t next_frame, const FrameAssemblerState& assembler,
                                    absl::Span<const float> handover_history) {
  PERSONA_RETURN_IF_ERROR(assembler_.Restore(assembler));
  if (handover_history.size() % motion::kFrameFeatureDims != 0 ||
      handover_history.size() > 2 * static_cast<size_t>(motion::kFrameFeatureDims)) {
    return absl::InvalidArgumentError("handover history must be at most two whole frames");
  }
  overlap_add_ = OverlapAdd(plan_, motion::kFrameFeatureDims, motion::kFaceOffset, next_window, next_frame,
                            handover_history);
  return absl::OkStatus();
}

void FrameFinaliser::AddWindow(int64_t k, absl::Span<const float> motion_features) {
  const int delay = plan_.body_delay_frames;
  if (delay == 0) {
    overlap_add_.AddWindow(k, motion_features);
    return;
  }
  // Frame i takes its body from frame i - delay (the window's first frame
  // for the first `delay`, which never contribute) and keeps its own face.
  constexpr int kDims = motion::kFrameFeatureDims, kBody = motion::kFaceOffset;
  delayed_.assign(motion_features.begin(), motion_features.end());
  for (int i = 0; i < plan_.window_frames; ++i) {
    const float* body = motion_features.data() + std::max(0, i - delay) * kDims;
    std::copy(body, body + kBody, delayed_.begin() + static_cast<size_t>(i) * kDims);
  }
  overlap_add_.AddWindow(k, delayed_);
}

std::vector<OutputFrame> FrameFinaliser::PopFinal(int64_t limit, bool end_of_stream,
                                                  absl::FunctionRef<float(int64_t)> frame_rms) {
  const int64_t first = overlap_add_.next_frame();
  scratch_.clear();
  const int64_t count = overlap_add_.PopFinal(limit, end_of_stream, &scratch_);
  std::vector<OutputFrame> frames;
  frames.reserve(static_cast<size_t>(count));
  for (int64_t i = 0; i < count; ++i) {
    const int64_t t = first + i;
    OutputFrame frame = assembler_.Next(t, scratch_.data() + i * motion::kFrameFeatureDims, frame_rms(t));
    frame.time_code_seconds = static_cast<double>(audio::MotionFrameStartSample(t)) / audio::kSampleRateHz;
    frames.push_back(std::move(frame));
  }
  return frames;
}

void FrameFinaliser::Clear() {
  overlap_add_ = OverlapAdd(plan_, motion::kFrameFeatureDims, motion::kFaceOffset);
  std::vector<float>().swap(scratch_);
  std::vector<float>().swap(delayed_);
}

size_t FrameFinaliser::RetainedBytes() const {
  return overlap_add_.retained_frames() * motion::kFrameFeatureDims * sizeof(double) +
         (scratch_.capacity() + delayed_.capacity()) * sizeof(float);
}

}  // namespace persona::engine
