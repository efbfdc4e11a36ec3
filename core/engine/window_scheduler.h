// WindowScheduler: which window of a stream comes next and what it carries
// over from the last. It submits windows in order, one in the model at a
// time; window k > 0 locks the content and style tokens that window k - 1
// generated over its overlap as its prefix, and every window's seed follows
// from the session's seed alone, so a stream's motion does not depend on
// how its audio was chunked or when its windows ran.
//
// Not thread-safe: owned by one Session and used under its lock.
#ifndef PERSONA_CORE_ENGINE_WINDOW_SCHEDULER_H_
#define PERSONA_CORE_ENGINE_WINDOW_SCHEDULER_H_

#include <array>
#include <cstdint>
#include <vector>

#include "core/engine/window_plan.h"
#include "core/model/gesture_model.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {

class WindowScheduler {
 public:
  WindowScheduler(const WindowPlan& plan, uint64_t session_seed);
  // A resumed stream (SessionCheckpoint): the next window is
  // `replay_window`, decoded again with every token locked to the given
  // ones (content per part, style per styled part as in WindowResult).
  WindowScheduler(const WindowPlan& plan, uint64_t session_seed, int64_t replay_window,
                  const std::array<std::vector<int32_t>, motion::kNumBodyParts>& content_tokens,
                  const std::array<std::vector<int32_t>, motion::kNumBodyParts>& style_tokens);

  // The window to submit next (the one in the model while in_flight()).
  int64_t next_window() const { return next_window_; }
  bool in_flight() const { return in_flight_; }
  // The audio ended after `total_frames` frames: the window count is known.
  void SetTotalFrames(int64_t total_frames);
  // Every window has been decoded (only once the audio ended).
  bool complete() const { return window_count_ >= 0 && next_window_ >= window_count_ && !in_flight_; }

  // True when the next window can go to the model: none is in flight, it is
  // one the stream needs, and its audio is in (`frames_ready` frames are).
  bool NextWindowReady(int64_t frames_ready) const;
  // First frame of the next window (negative while it includes pre-roll).
  int64_t next_window_start() const { return plan_.WindowStart(next_window_); }
  // The next window's seed and locked prefix (the whole window when it is
  // a resumed stream's replay).
  void FillCarryOver(model::WindowRequest* request) const;
  // The last decoded window's tokens (for a SessionCheckpoint).
  const std::array<std::vector<int32_t>, motion::kNumBodyParts>& previous_tokens() const { return previous_tokens_; }
  const std::array<std::vector<int32_t>, motion::kNumBodyParts>& previous_style_tokens() const {
    return previous_style_tokens_;
  }

  // The next window went to the model. Returns the first frame any later
  // window reads: older features are done with.
  int64_t OnSubmitted();
  // The window in flight came back decoded.
  void OnDecoded(const model::WindowResult& result);

 private:
  const WindowPlan plan_;
  const uint64_t session_seed_;
  int64_t next_window_ = 0;
  int64_t window_count_ = -1;  // Known at end of audio.
  bool in_flight_ = false;
  bool replaying_ = false;  // next_window_ is a resumed stream's replay.
  std::array<std::vector<int32_t>, motion::kNumBodyParts> previous_tokens_;
  std::array<std::vector<int32_t>, motion::kNumBodyParts> previous_style_tokens_;
};

// The seed of window `window` of a session seeded `session_seed`.
uint64_t WindowSeed(uint64_t session_seed, int64_t window);

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_WINDOW_SCHEDULER_H_
