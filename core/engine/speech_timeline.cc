#include "core/engine/speech_timeline.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace persona::engine {

SpeechTimeline::SpeechTimeline(const audio::FeatureResumePoint& point, int64_t first_sample)
    : features_(point),
      samples_to_skip_(std::max<int64_t>(0, audio::ResumeSample(point.frame) - first_sample)),
      rms_first_frame_(point.frame) {}

void SpeechTimeline::MarkAudioStarted(absl::Time now) {
  if (first_audio_time_ == absl::InfinitePast()) first_audio_time_ = now;
}

void SpeechTimeline::Push(absl::Span<const float> samples_16k, absl::Time now) {
  if (finished()) return;
  const size_t skipped = static_cast<size_t>(std::min<int64_t>(samples_to_skip_, samples_16k.size()));
  samples_to_skip_ -= static_cast<int64_t>(skipped);
  features_.Push(samples_16k.subspan(skipped));
  RecordNewFrames();
  arrivals_.emplace_back(features_.total_samples(), now);
}

void SpeechTimeline::Finish(absl::Time now) {
  if (finished()) return;
  features_.Finish();
  RecordNewFrames();
  end_of_audio_time_ = now;
}

void SpeechTimeline::RecordNewFrames() {
  for (int64_t t = rms_first_frame_ + static_cast<int64_t>(rms_.size()); t < features_.num_frames_ready(); ++t) {
    const float* frame = features_.Frame(t);
    rms_.push_back(frame != nullptr ? frame[audio::kRmsFeature] : 0.0f);
  }
}

absl::Status SpeechTimeline::CopyWindow(int64_t start_frame, int64_t frames, std::vector<float>* frame_features,
                                        std::vector<float>* mel_frames) const {
  const int64_t total_frames = finished() ? features_.num_frames_ready() : -1;
  const auto is_real = [&](int64_t t) { return t >= 0 && (total_frames < 0 || t < total_frames); };
  const int64_t last_real =
      (total_frames >= 0 ? std::min(start_frame + frames, total_frames) : start_frame + frames) - 1;
  const std::vector<float> silence = features_.SilenceFeaturesAt(last_real);

  frame_features->resize(static_cast<size_t>(frames) * audio::kFrameFeatureDims);
  for (int64_t i = 0; i < frames; ++i) {
    const int64_t t = start_frame + i;
    const float* row = silence.data();
    if (is_real(t)) {
      row = features_.Frame(t);
      if (row == nullptr) {
        return absl::InternalError(absl::StrCat("window at frame ", start_frame, " needs features of frame ", t,
                                                " that were already discarded"));
      }
    }
    std::copy_n(row, audio::kFrameFeatureDims, frame_features->begin() + i * audio::kFrameFeatureDims);
  }
  if (mel_frames == nullptr) return absl::OkStatus();
  // The 100 Hz rows whose centres fall in the window's samples; the pre-roll
  // part of a window is silence, and every band of a silent row sits at the
  // floor.
  const int64_t mel_rows = frames * audio::kMelFrameRateHz / audio::kMotionFrameRateHz;
  const int64_t preroll_rows = start_frame < 0 ? -start_frame * audio::kMelFrameRateHz / audio::kMotionFrameRateHz : 0;
  const int64_t first_mel = audio::FirstMelFrameOf(std::max<int64_t>(start_frame, 0));
  mel_frames->assign(static_cast<size_t>(mel_rows) * audio::kNumMels, silence[0]);
  for (int64_t n = 0; n + preroll_rows < mel_rows && first_mel + n < features_.num_mel_frames_ready(); ++n) {
    const float* row = features_.MelFrame(first_mel + n);
    if (row == nullptr) {
      return absl::InternalError(absl::StrCat("window at frame ", start_frame, " needs mel row ", first_mel + n,
                                              " that was already discarded"));
    }
    std::copy_n(row, audio::kNumMels, mel_frames->begin() + (n + preroll_rows) * audio::kNumMels);
  }
  return absl::OkStatus();
}

void SpeechTimeline::DiscardFeaturesBefore(int64_t frame) {
  features_.DiscardFramesBefore(frame);
  features_.DiscardMelFramesBefore(audio::FirstMelFrameOf(frame));
}

float SpeechTimeline::FrameRms(int64_t t) const {
  const int64_t index = t - rms_first_frame_;
  return index >= 0 && index < static_cast<int64_t>(rms_.size()) ? rms_[index] : 0.0f;
}

absl::Time SpeechTimeline::FrameCompletedAt(int64_t t) {
  const int64_t needed = std::min(audio::MotionFrameStartSample(t + 1), features_.total_samples());
  while (!arrivals_.empty() && arrivals_.front().first < needed) arrivals_.pop_front();
  return !arrivals_.empty() ? arrivals_.front().second : end_of_audio_time_;
}

void SpeechTimeline::ReleaseFramesBefore(int64_t frame) {
  while (!rms_.empty() && rms_first_frame_ < frame) {
    rms_.pop_front();
    ++rms_first_frame_;
  }
}

void SpeechTimeline::Clear() {
  features_ = audio::StreamingFeatureExtractor();
  rms_ = {};
  arrivals_ = {};
}

size_t SpeechTimeline::RetainedBytes() const {
  return features_.frame_features().capacity() * sizeof(float) + features_.mel_frames().capacity() * sizeof(float) +
         rms_.size() * sizeof(float) + arrivals_.size() * sizeof(std::pair<int64_t, absl::Time>);
}

}  // namespace persona::engine
