// TranscriptWindow: the transcript words a session still needs, as word
// ids per motion frame of a window for the semantic predictor. Words are
// validated as they arrive and dropped once every later window starts past
// their end, so the pending list stays within its limit on any stream.
//
// Not thread-safe: owned by one Session and used under its lock.
#ifndef PERSONA_CORE_ENGINE_TRANSCRIPT_WINDOW_H_
#define PERSONA_CORE_ENGINE_TRANSCRIPT_WINDOW_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"

#include "core/engine/session_options.h"

namespace persona::engine {

class TranscriptWindow {
 public:
  TranscriptWindow(size_t max_pending_words, int text_buckets);

  // INVALID_ARGUMENT for a word ValidateWordTiming refuses, RESOURCE_EXHAUSTED
  // past max_pending_words; either way no word of the call is kept.
  absl::Status Add(absl::Span<const WordTiming> words);
  // The hashed id of the word spoken at each frame of [start_frame,
  // start_frame + frames) (0 where none); empty while no word is pending,
  // which the model reads as "no transcript".
  std::vector<int32_t> WordIds(int64_t start_frame, int64_t frames) const;
  // Drops the words that end before `seconds`.
  void DiscardEndedBefore(double seconds);

  void Clear();
  size_t RetainedBytes() const { return words_.capacity() * sizeof(WordTiming); }

 private:
  const size_t max_pending_words_;
  const int text_buckets_;
  std::vector<WordTiming> words_;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_TRANSCRIPT_WINDOW_H_
