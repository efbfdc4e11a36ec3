// Collects streamed MotionFrames into a BEAT2-layout clip (axis-angle poses,
// expressions, translation, betas) and, optionally, JSON lines. Validates
// what the server sends: contiguous indices and the announced layout. Not
// thread-safe.
#ifndef PERSONA_CLIENT_MOTION_OUTPUT_H_
#define PERSONA_CLIENT_MOTION_OUTPUT_H_

#include <fstream>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "core/motion/motion_clip.h"
#include "proto/persona/v1/gesture_service.pb.h"

namespace persona::client {

class MotionOutput {
 public:
  // `jsonl_path` empty: no JSON lines.
  absl::Status Open(const std::string& jsonl_path);
  void Start(const persona::v1::SessionStarted& started);
  absl::Status Add(const persona::v1::MotionFrame& frame);
  const motion::MotionClip& clip() const { return clip_; }
  int64_t frames() const { return clip_.num_frames; }

 private:
  persona::v1::ChannelLayout layout_;
  motion::MotionClip clip_;
  std::unique_ptr<std::ofstream> jsonl_;
};

}  // namespace persona::client

#endif  // PERSONA_CLIENT_MOTION_OUTPUT_H_
