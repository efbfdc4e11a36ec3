#include "core/engine/window_scheduler.h"

#include <algorithm>

#include "core/audio/features.h"

namespace persona::engine {

uint64_t WindowSeed(uint64_t session_seed, int64_t window) {
  // splitmix64 of the session seed and the window index.
  uint64_t x = session_seed + 0x9e3779b97f4a7c15ULL * static_cast<uint64_t>(window + 1);
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

WindowScheduler::WindowScheduler(const WindowPlan& plan, uint64_t session_seed)
    : plan_(plan), session_seed_(session_seed) {}

WindowScheduler::WindowScheduler(const WindowPlan& plan, uint64_t session_seed, int64_t replay_window,
                                 const std::array<std::vector<int32_t>, motion::kNumBodyParts>& content_tokens,
                                 const std::array<std::vector<int32_t>, motion::kNumBodyParts>& style_tokens)
    : plan_(plan),
      session_seed_(session_seed),
      next_window_(replay_window),
      replaying_(true),
      previous_tokens_(content_tokens),
      previous_style_tokens_(style_tokens) {}

void WindowScheduler::SetTotalFrames(int64_t total_frames) {
  window_count_ = total_frames == 0 ? 0 : plan_.WindowCount(total_frames);
}

bool WindowScheduler::NextWindowReady(int64_t frames_ready) const {
  if (in_flight_) return false;
  if (window_count_ >= 0) return next_window_ < window_count_;
  return frames_ready >= plan_.WindowEnd(next_window_);
}

void WindowScheduler::FillCarryOver(model::WindowRequest* request) const {
  request->seed = WindowSeed(session_seed_, next_window_);
  if (replaying_) {
    // Nothing to draw: the window's motion follows from its tokens.
    request->locked_tokens = previous_tokens_;
    request->locked_style_tokens = previous_style_tokens_;
    return;
  }
  if (next_window_ == 0) return;
  const int hop_tokens = plan_.hop_tokens(), locked = plan_.locked_prefix_tokens();
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    const auto& previous = previous_tokens_[part];
    request->locked_tokens[part].assign(previous.begin() + hop_tokens, previous.begin() + hop_tokens + locked);
    // The prefix keeps its style too, so its motion does not change at the
    // handover.
    const auto& style = previous_style_tokens_[part];
    if (!style.empty()) {
      const size_t layers = style.size() / previous.size();
      request->locked_style_tokens[part].assign(style.begin() + hop_tokens * layers,
                                                style.begin() + (hop_tokens + locked) * layers);
    }
  }
}

int64_t WindowScheduler::OnSubmitted() {
  in_flight_ = true;
  return std::max<int64_t>(0, plan_.WindowStart(next_window_ + 1));
}

void WindowScheduler::OnDecoded(const model::WindowResult& result) {
  in_flight_ = false;
  replaying_ = false;
  previous_tokens_ = result.content_tokens;
  previous_style_tokens_ = result.style_tokens;
  ++next_window_;
}

}  // namespace persona::engine
