// What a streaming session produces, and the interface it delivers it to.
#ifndef PERSONA_CORE_ENGINE_FRAME_SINK_H_
#define PERSONA_CORE_ENGINE_FRAME_SINK_H_

#include <array>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {

struct SessionCheckpoint;  // core/engine/session_checkpoint.h

// One SMPL-X parameter frame at 30 fps.
struct OutputFrame {
  int64_t index = 0;              // 0, 1, 2, ... without gaps or repeats.
  double time_code_seconds = 0;   // First audio sample of the frame / 16 kHz.
  std::array<float, motion::kPoseDims> poses{};         // Axis-angle, 55 joints.
  std::array<float, motion::kNumExpressions> expressions{};
  std::array<float, 3> transl{};  // Metres.
};

struct SessionSummary {
  int64_t frames = 0;
  double audio_seconds = 0;
  double compute_seconds = 0;             // This session's share of model time.
  double first_frame_latency_seconds = 0; // First audio received -> first frame.
  // The style references' model::StyleCondition::resembled_speakers (empty
  // without a reference).
  std::vector<float> style_resembled_speakers;
};

// Receives a session's output. Calls come from the engine's threads, one at
// a time per session and in order: OnFrames (any number of times), then
// exactly one of OnFinished or OnError. Implementations must not block
// (queue and return). They may call Session::Cancel (deliveries are made
// without the session's locks) but should not push audio from inside a call.
class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual void OnFrames(std::vector<OutputFrame> frames) = 0;
  virtual void OnFinished(const SessionSummary& summary) = 0;
  virtual void OnError(const absl::Status& status) = 0;
  // The session can take more audio again (see Session::PushAudio).
  virtual void OnAudioCapacity() {}
  // Where the stream could resume from, once every frame below
  // checkpoint.next_frame was delivered (SessionOptions::checkpoints).
  virtual void OnCheckpoint(const SessionCheckpoint& checkpoint) {}
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_FRAME_SINK_H_
