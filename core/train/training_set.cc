#include "core/train/training_set.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/audio/features.h"
#include "core/data/phonemes.h"
#include "core/model/gesture_model.h"
#include "core/motion/skeleton.h"
#include "core/motion/smplx_layout.h"
#include "core/util/status_macros.h"

namespace persona::train {
namespace {

constexpr int kMelBins = audio::kNumMels;

// Per frame, the mean joint speed (m/s) of the upper body and hands, pelvis
// at the origin, smoothed by a centred moving average.
std::vector<float> ActivityOf(const data::Beat2Clip& source) {
  motion::MotionClip clip = source.motion.num_frames == source.num_frames
                                ? source.motion
                                : motion::FeaturesToClip(source.features, source.origin, source.motion.betas);
  std::fill(clip.trans.begin(), clip.trans.end(), 0.0);
  const std::vector<float> positions = motion::SmplxSkeleton::Default().ForwardKinematics(clip);
  std::vector<int> joints(motion::PartJoints(motion::BodyPart::kUpper).begin(),
                          motion::PartJoints(motion::BodyPart::kUpper).end());
  for (int joint : motion::PartJoints(motion::BodyPart::kHands)) joints.push_back(joint);
  const int frames = clip.num_frames;
  std::vector<float> speed(frames, 0.0f);
  for (int t = 0; t < frames; ++t) {
    const int next = std::min(t + 1, frames - 1), previous = std::max(t - 1, 0);
    if (next == previous) continue;
    double sum = 0;
    for (int joint : joints) {
      double norm = 0;
      for (int c = 0; c < 3; ++c) {
        const double d = positions[(static_cast<size_t>(next) * motion::kNumJoints + joint) * 3 + c] -
                         positions[(static_cast<size_t>(previous) * motion::kNumJoints + joint) * 3 + c];
        norm += d * d;
      }
      sum += std::sqrt(norm) * motion::kFrameRateHz / (next - previous);
    }
    speed[t] = static_cast<float>(sum / joints.size());
  }
  std::vector<float> smoothed(frames, 0.0f);
  const int half = kActivitySmoothingFrames / 2;
  for (int t = 0; t < frames; ++t) {
    double sum = 0;
    int count = 0;
    for (int u = std::max(0, t - half); u <= std::min(frames - 1, t + half); ++u, ++count) sum += speed[u];
    smoothed[t] = static_cast<float>(sum / std::max(count, 1));
  }
  return smoothed;
}

}  // namespace

absl::Status DataSource::Validate() const {
  if (data_dir.empty() == motion_npz.empty()) {
    return absl::InvalidArgumentError("give either a BEAT2 directory or one motion npz (with its audio)");
  }
  if (!motion_npz.empty() && audio.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("motion ", motion_npz, " needs its audio file"));
  }
  if (!(train_fraction > 0.0 && train_fraction <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("train_fraction ", train_fraction, " must be in (0, 1]"));
  }
  if (train_fraction >= 1.0 && held_out_end_fraction != 1.0) {
    // Unsplit clips hold out the evaluation split, which has no end to move.
    return absl::InvalidArgumentError("a held-out end needs split clips (train_fraction < 1)");
  }
  if (train_fraction < 1.0 && !(held_out_end_fraction > train_fraction && held_out_end_fraction <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("held-out end ", held_out_end_fraction,
                                                   " must be in (train_fraction ", train_fraction, ", 1]"));
  }
  if (!motion_npz.empty() && train_fraction >= 1.0) {
    // One clip and nothing held out: there would be no evaluation data.
    return absl::InvalidArgumentError("a single clip needs train_fraction < 1 to hold out its tail");
  }
  return absl::OkStatus();
}

absl::StatusOr<data::Beat2Dataset> OpenDataset(const DataSource& source, bool held_out) {
  PERSONA_RETURN_IF_ERROR(source.Validate());
  data::Beat2DatasetOptions options;
  options.speakers = source.speakers;
  options.max_clips = source.max_clips;
  options.keep_raw_motion = true;
  if (held_out) {
    options.begin_fraction = source.train_fraction < 1.0 ? source.train_fraction : 0.0;
    options.end_fraction = source.held_out_end_fraction;
  } else {
    options.begin_fraction = 0.0;
    options.end_fraction = source.train_fraction;
  }
  if (!source.motion_npz.empty()) {
    data::Beat2Dataset::ClipFiles files;
    files.motion_npz = source.motion_npz;
    files.audio = source.audio;
    files.textgrid = source.textgrid;
    files.sem = source.sem;
    return data::Beat2Dataset::OpenClip(files, options);
  }
  // The held-out data of a directory is the tail of the training clips when
  // they are split, otherwise the evaluation split.
  options.split = held_out && source.train_fraction >= 1.0 ? source.eval_split : source.train_split;
  return data::Beat2Dataset::Open(source.data_dir, options);
}

std::vector<model::SpeakerEntry> SpeakersOf(const data::Beat2Dataset& dataset) {
  std::map<int, std::string> names;
  for (const data::Beat2Clip& clip : dataset.clips()) {
    std::vector<std::string> fields = absl::StrSplit(clip.id, '_');
    std::string name = fields.size() > 1 ? fields[1] : absl::StrCat("speaker", clip.speaker_id);
    names.emplace(clip.speaker_id, name);
  }
  std::vector<model::SpeakerEntry> speakers;
  for (const auto& [id, name] : names) speakers.push_back({absl::StrCat(id), name, false});
  return speakers;
}

absl::StatusOr<motion::Normalizer> NormalizerFromData(const data::Beat2Dataset& dataset) {
  // Per dimension, over the frames of the clips that captured its part: a
  // part at rest in an imported clip would pull its statistics to zero.
  std::vector<double> sum(motion::kFrameFeatureDims, 0.0), sum_sq(motion::kFrameFeatureDims, 0.0);
  std::vector<int64_t> frames_of_dim(motion::kFrameFeatureDims, 0);
  int64_t frames = 0;
  for (const data::Beat2Clip& clip : dataset.clips()) {
    for (motion::BodyPart part : motion::kAllBodyParts) {
      if (!clip.part_known[static_cast<int>(part)]) continue;
      const int begin = motion::PartOffset(part), end = begin + motion::PartDims(part);
      for (int t = 0; t < clip.features.num_frames; ++t) {
        const float* row = clip.features.Frame(t);
        for (int d = begin; d < end; ++d) {
          sum[d] += row[d];
          sum_sq[d] += static_cast<double>(row[d]) * row[d];
        }
      }
      for (int d = begin; d < end; ++d) frames_of_dim[d] += clip.features.num_frames;
    }
    frames += clip.features.num_frames;
  }
  if (frames < 2) return absl::InvalidArgumentError("too few frames to compute normalisation statistics");
  std::vector<float> mean(motion::kFrameFeatureDims, 0.0f), std(motion::kFrameFeatureDims, 1.0f);
  for (int d = 0; d < motion::kFrameFeatureDims; ++d) {
    if (frames_of_dim[d] < 2) continue;  // No clip captured the part: identity.
    const double m = sum[d] / frames_of_dim[d];
    mean[d] = static_cast<float>(m);
    std[d] = static_cast<float>(std::sqrt(std::max(0.0, sum_sq[d] / frames_of_dim[d] - m * m)));
  }
  return motion::Normalizer::FromMeanStd(mean, std);
}

absl::StatusOr<TrainingSet> TrainingSet::Create(const data::Beat2Dataset& dataset,
                                                const motion::Normalizer& normalizer,
                                                const model::ModelConfig& config, int stride_frames) {
  return Build(dataset, normalizer, config, stride_frames, /*require_windows=*/true);
}

absl::StatusOr<TrainingSet> TrainingSet::CreateForEvaluation(const data::Beat2Dataset& dataset,
                                                             const motion::Normalizer& normalizer,
                                                             const model::ModelConfig& config, int stride_frames) {
  return Build(dataset, normalizer, config, stride_frames, /*require_windows=*/false);
}

absl::StatusOr<TrainingSet> TrainingSet::Build(const data::Beat2Dataset& dataset,
                                               const motion::Normalizer& normalizer,
                                               const model::ModelConfig& config, int stride_frames,
                                               bool require_windows) {
  if (stride_frames < 1) return absl::InvalidArgumentError("window stride must be >= 1");
  TrainingSet set;
  set.window_frames_ = config.window_frames;
  set.downsample_ = config.downsample_factor();
  set.windows_of_speaker_.resize(config.speakers.size());
  set.windows_of_speaker_part_.resize(config.speakers.size());
  set.coverage_.seconds_of_speaker_part.assign(config.speakers.size(), {});
  const std::vector<std::string>& vocabulary = dataset.vocabulary();
  std::vector<bool> speaker_seen(config.speakers.size(), false);
  std::vector<std::vector<float>> activity;  // Per clip and frame.
  for (const data::Beat2Clip& source : dataset.clips()) {
    const int speaker_index = config.SpeakerIndex(absl::StrCat(source.speaker_id));
    if (speaker_index < 0) {
      return absl::InvalidArgumentError(absl::StrCat("clip ", source.id, ": speaker ", source.speaker_id,
                                                     " is not one of the model's speakers"));
    }
    TrainingClip clip;
    clip.id = source.id;
    clip.speaker_index = speaker_index;
    clip.num_frames = source.num_frames;
    clip.begin_frame = source.begin_frame;
    clip.part_known = source.part_known;
    motion::FeatureSequence features = source.features;
    normalizer.Normalize(&features);
    clip.features = std::move(features.values);
    clip.audio_features = source.audio_features;
    clip.first_mel_frame = source.first_mel_frame;
    clip.mel_frames = source.mel_frames;
    clip.has_text = source.has_text;
    clip.has_sem = source.has_sem;
    clip.word_ids.assign(source.num_frames, 0);
    if (source.has_text) {
      for (int t = 0; t < source.num_frames; ++t) {
        const int32_t id = source.word_ids[t];
        // Id 0 is silence and -1 no interval: both are "no word" to the model.
        if (id > 0) clip.word_ids[t] = model::HashWord(vocabulary[id], config.text_buckets);
      }
    }
    clip.phones = source.phones;
    clip.sem_category = source.sem_category;
    clip.sem_intensity = source.sem_intensity;
    activity.push_back(ActivityOf(source));

    ++set.coverage_.num_clips;
    if (clip.has_text) ++set.coverage_.clips_with_text;
    if (clip.has_text && std::any_of(clip.phones.begin(), clip.phones.end(), [](int16_t p) { return p >= 0; })) {
      ++set.coverage_.clips_with_phones;
    }
    if (clip.has_sem) ++set.coverage_.clips_with_sem;
    speaker_seen[speaker_index] = true;
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      if (clip.part_known[part]) {
        set.coverage_.seconds_of_speaker_part[speaker_index][part] +=
            static_cast<double>(clip.num_frames) / motion::kFrameRateHz;
      }
    }

    const int clip_index = static_cast<int>(set.clips_.size());
    for (int start = 0; start + set.window_frames_ <= clip.num_frames; start += stride_frames) {
      set.windows_of_speaker_[speaker_index].push_back(static_cast<int>(set.windows_.size()));
      for (int part = 0; part < motion::kNumBodyParts; ++part) {
        if (clip.part_known[part]) {
          set.windows_of_speaker_part_[speaker_index][part].push_back(static_cast<int>(set.windows_.size()));
        }
      }
      set.windows_.push_back({clip_index, start});
    }
    set.clips_.push_back(std::move(clip));
  }
  set.coverage_.num_speakers = static_cast<int>(std::count(speaker_seen.begin(), speaker_seen.end(), true));
  // Activity classes: quintiles over each speaker's frames.
  for (size_t speaker = 0; speaker < config.speakers.size(); ++speaker) {
    std::vector<float> all;
    for (size_t c = 0; c < set.clips_.size(); ++c) {
      if (set.clips_[c].speaker_index == static_cast<int>(speaker)) all.insert(all.end(), activity[c].begin(), activity[c].end());
    }
    if (all.empty()) continue;
    std::sort(all.begin(), all.end());
    std::vector<float> bounds;
    for (int k = 1; k < kActivityClasses; ++k) bounds.push_back(all[all.size() * k / kActivityClasses]);
    for (size_t c = 0; c < set.clips_.size(); ++c) {
      TrainingClip& clip = set.clips_[c];
      if (clip.speaker_index != static_cast<int>(speaker)) continue;
      clip.activity_class.resize(clip.num_frames);
      for (int t = 0; t < clip.num_frames; ++t) {
        clip.activity_class[t] = static_cast<int8_t>(std::upper_bound(bounds.begin(), bounds.end(), activity[c][t]) -
                                                     bounds.begin());
      }
    }
  }
  if (require_windows && set.windows_.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("no clip has the ", set.window_frames_,
                                                   " frames of one training window"));
  }
  return set;
}

const std::vector<int>& TrainingSet::WindowsOfSpeaker(int speaker_index) const {
  return windows_of_speaker_[speaker_index];
}

const std::vector<int>& TrainingSet::WindowsOfSpeaker(int speaker_index, motion::BodyPart part) const {
  return windows_of_speaker_part_[speaker_index][static_cast<int>(part)];
}

TokenLabels TrainingSet::Labels(int window, int num_semantic_classes) const {
  const WindowRef& ref = windows_[window];
  const TrainingClip& clip = clips_[ref.clip];
  const int tokens = tokens_per_window();
  TokenLabels labels;
  labels.phones.assign(tokens, -1);
  labels.semantic_targets.assign(static_cast<size_t>(tokens) * num_semantic_classes, 0.0f);
  labels.semantic_valid.assign(tokens, 0);
  labels.intensity.assign(tokens, 0.0f);
  for (int k = 0; k < tokens; ++k) {
    const int first = ref.start + k * downsample_;
    if (clip.has_text) {
      // The token's phone: the most frequent label among its frames (the
      // earliest wins a tie), so a token is never labelled by a minority.
      std::map<int, int> counts;
      for (int f = first; f < first + downsample_; ++f) {
        if (clip.phones[f] >= 0) ++counts[clip.phones[f]];
      }
      int best = -1, best_count = 0;
      for (int f = first; f < first + downsample_; ++f) {
        const int phone = clip.phones[f];
        if (phone >= 0 && counts[phone] > best_count) {
          best = phone;
          best_count = counts[phone];
        }
      }
      labels.phones[k] = best;
    }
    if (clip.has_sem) {
      float intensity = 0.0f;
      for (int f = first; f < first + downsample_; ++f) {
        const int category = clip.sem_category[f];
        if (category >= 0 && category < num_semantic_classes) {
          labels.semantic_targets[static_cast<size_t>(k) * num_semantic_classes + category] = 1.0f;
          labels.semantic_valid[k] = 1;
        }
        intensity += clip.sem_intensity[f];
      }
      labels.intensity[k] = intensity / static_cast<float>(downsample_);
    } else if (!clip.activity_class.empty()) {
      double sum = 0;
      for (int f = first; f < first + downsample_; ++f) sum += clip.activity_class[f];
      const int category = std::clamp(static_cast<int>(std::lround(sum / downsample_)), 0, kActivityClasses - 1);
      if (category < num_semantic_classes) {
        labels.semantic_targets[static_cast<size_t>(k) * num_semantic_classes + category] = 1.0f;
        labels.semantic_valid[k] = 1;
      }
    }
  }
  return labels;
}

std::vector<float> ClipMelRows(const TrainingClip& clip, int start, int frames) {
  const int64_t rows = static_cast<int64_t>(frames) * audio::kMelFrameRateHz / audio::kMotionFrameRateHz;
  const int64_t first = audio::FirstMelFrameOf(clip.begin_frame + start) - clip.first_mel_frame;
  const int64_t available = static_cast<int64_t>(clip.mel_frames.size()) / kMelBins;
  std::vector<float> mel(static_cast<size_t>(rows) * kMelBins, 0.0f);
  for (int64_t n = 0; n < rows && first + n < available; ++n) {
    std::copy_n(clip.mel_frames.begin() + (first + n) * kMelBins, kMelBins, mel.begin() + n * kMelBins);
  }
  return mel;
}

std::vector<float> TrainingSet::WindowMel(int window) const {
  const WindowRef& ref = windows_[window];
  return ClipMelRows(clips_[ref.clip], ref.start, window_frames_);
}

}  // namespace persona::train
