// SpeechTimeline: a session's speech on the motion-frame clock. It extracts
// features incrementally from 16 kHz samples, keeps each frame's audio RMS
// until the frame is delivered (for silence detection), remembers when the
// audio completing each frame arrived (for the audio-to-frame lag) and
// hands a window its feature rows.
//
// Everything it retains is bounded: features back to the oldest window still
// to be generated, RMS and arrival times back to the oldest frame still to
// be delivered.
//
// Not thread-safe: owned by one Session and used under its lock.
#ifndef PERSONA_CORE_ENGINE_SPEECH_TIMELINE_H_
#define PERSONA_CORE_ENGINE_SPEECH_TIMELINE_H_

#include <cstddef>
#include <cstdint>
#include <deque>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "absl/types/span.h"

#include "core/audio/features.h"

namespace persona::engine {

class SpeechTimeline {
 public:
  // A stream from its start.
  SpeechTimeline() = default;
  // A stream continued from `point` (a resumed session): the first sample
  // pushed is the stream's 16 kHz sample `first_sample`, at most
  // audio::ResumeSample(point.frame); samples before that one are dropped.
  SpeechTimeline(const audio::FeatureResumePoint& point, int64_t first_sample);

  // Marks the arrival of the stream's first audio (later calls do nothing).
  // Separate from Push: a resampler may hold a first short chunk back.
  void MarkAudioStarted(absl::Time now);
  // Appends 16 kHz samples that arrived at `now`. Ignored after Finish.
  void Push(absl::Span<const float> samples_16k, absl::Time now);
  // No more audio (the resampler's tail already pushed): completes the last
  // frames.
  void Finish(absl::Time now);

  bool finished() const { return features_.finished(); }
  // Frames [0, frames_ready()) have final features; all frames once finished.
  int64_t frames_ready() const { return features_.num_frames_ready(); }
  int64_t total_samples() const { return features_.total_samples(); }
  double received_seconds() const { return static_cast<double>(features_.total_samples()) / audio::kSampleRateHz; }
  // InfinitePast until MarkAudioStarted.
  absl::Time first_audio_time() const { return first_audio_time_; }

  // The feature rows of the window over frames [start_frame, start_frame +
  // frames) into `frame_features` (kFrameFeatureDims per frame) and, when
  // `mel_frames` is not null, its 100 Hz log-mel rows (kNumMels each).
  // Frames before the stream's start or past its end read as silence at the
  // stream's own log-mel floor as of the window's last real frame, so the
  // result does not depend on how the audio was chunked. INTERNAL if the
  // window needs rows already discarded.
  absl::Status CopyWindow(int64_t start_frame, int64_t frames, std::vector<float>* frame_features,
                          std::vector<float>* mel_frames) const;
  // No window will read frames before `frame` again.
  void DiscardFeaturesBefore(int64_t frame);

  // Where the features could be computed again from (SessionCheckpoint):
  // see StreamingFeatureExtractor::ResumePointAt.
  absl::StatusOr<audio::FeatureResumePoint> ResumePointAt(int64_t frame) const {
    return features_.ResumePointAt(frame);
  }

  // Audio RMS of frame t (0 where unknown).
  float FrameRms(int64_t t) const;
  // When the audio completing frame t arrived (the end of audio for frames
  // it completed); InfinitePast if no audio arrived. Ask for frames in
  // increasing order: arrivals before frame t are dropped.
  absl::Time FrameCompletedAt(int64_t t);
  // Frames before `frame` have been delivered: their RMS is dropped.
  void ReleaseFramesBefore(int64_t frame);

  // Frees every buffer (the session closed).
  void Clear();
  // Bytes of the buffers held now.
  size_t RetainedBytes() const;

 private:
  void RecordNewFrames();

  audio::StreamingFeatureExtractor features_;
  // Samples still to drop before the extractor's first (a resumed stream).
  int64_t samples_to_skip_ = 0;
  // Per-frame audio RMS of frames rms_first_frame_, rms_first_frame_ + 1, ...
  std::deque<float> rms_;
  int64_t rms_first_frame_ = 0;
  // (total 16 kHz samples after a push, its arrival time), oldest first.
  std::deque<std::pair<int64_t, absl::Time>> arrivals_;
  absl::Time first_audio_time_ = absl::InfinitePast();
  absl::Time end_of_audio_time_ = absl::InfinitePast();
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_SPEECH_TIMELINE_H_
