#include "core/engine/transcript_window.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

#include "core/audio/features.h"
#include "core/model/gesture_model.h"
#include "core/util/status_macros.h"

namespace persona::engine {

TranscriptWindow::TranscriptWindow(size_t max_pending_words, int text_buckets)
    : max_pending_words_(max_pending_words), text_buckets_(text_buckets) {}

absl::Status TranscriptWindow::Add(absl::Span<const WordTiming> words) {
  for (const WordTiming& word : words) PERSONA_RETURN_IF_ERROR(ValidateWordTiming(word));
  if (words_.size() + words.size() > max_pending_words_) {
    return absl::ResourceExhaustedError(absl::StrCat("more than ", max_pending_words_, " pending transcript words"));
  }
  words_.insert(words_.end(), words.begin(), words.end());
  return absl::OkStatus();
}

std::vector<int32_t> TranscriptWindow::WordIds(int64_t start_frame, int64_t frames) const {
  std::vector<int32_t> ids;
  if (words_.empty()) return ids;
  ids.assign(static_cast<size_t>(frames), 0);
  for (int64_t i = 0; i < frames; ++i) {
    const double time = static_cast<double>(start_frame + i) / audio::kMotionFrameRateHz;
    for (const WordTiming& word : words_) {
      if (word.start_seconds <= time && time <= word.end_seconds) {
        ids[i] = model::HashWord(word.word, text_buckets_);
        break;
      }
    }
  }
  return ids;
}

void TranscriptWindow::DiscardEndedBefore(double seconds) {
  words_.erase(
      std::remove_if(words_.begin(), words_.end(), [&](const WordTiming& w) { return w.end_seconds < seconds; }),
      words_.end());
}

void TranscriptWindow::Clear() {
  words_.clear();
  words_.shrink_to_fit();
}

}  // namespace persona::engine
