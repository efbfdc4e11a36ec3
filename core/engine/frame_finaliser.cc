#include "core/engine/frame_finaliser.h"

#include <utility>

#include "core/audio/features.h"
#include "core/motion/smplx_layout.h"
#include "core/util/status_macros.h"

namespace persona::engine {

FrameFinaliser::FrameFinaliser(const WindowPlan& plan, std::vector<float> rest_pose)
    : plan_(plan),
      overlap_add_(plan, motion::kFrameFeatureDims),
      assembler_(PostprocessOptions{}, std::move(rest_pose)) {}

absl::Status FrameFinaliser::Resume(int64_t next_window, int64_t next_frame, const FrameAssemblerState& assembler) {
  PERSONA_RETURN_IF_ERROR(assembler_.Restore(assembler));
  overlap_add_ = OverlapAdd(plan_, motion::kFrameFeatureDims, next_window, next_frame);
  return absl::OkStatus();
}

void FrameFinaliser::AddWindow(int64_t k, absl::Span<const float> motion_features) {
  overlap_add_.AddWindow(k, motion_features);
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
  overlap_add_ = OverlapAdd(plan_, motion::kFrameFeatureDims);
  std::vector<float>().swap(scratch_);
}

size_t FrameFinaliser::RetainedBytes() const {
  return overlap_add_.retained_frames() * motion::kFrameFeatureDims * sizeof(double) +
         scratch_.capacity() * sizeof(float);
}

}  // namespace persona::engine
