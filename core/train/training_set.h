// The data side of training and evaluation, torch-free: where the clips come
// from (a BEAT2 directory or one npz + wav pair, split into a training range
// and a held-out range), the model's speaker list, the normalisation
// statistics, and TrainingSet, the normalised windows with their labels
// reduced to the token rate (4 motion frames per token).
//
// Labels are never faked: a clip without a TextGrid contributes no phoneme
// targets and no words, a clip without a sem file no semantic targets, and
// LabelCoverage says which losses can run at all.
#ifndef PERSONA_CORE_TRAIN_TRAINING_SET_H_
#define PERSONA_CORE_TRAIN_TRAINING_SET_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/beat2_dataset.h"
#include "core/model/model_config.h"
#include "core/motion/normalizer.h"

namespace persona::train {

// Where the data is. Exactly one of `data_dir` or `motion_npz` (+ `audio`).
// A value type.
struct DataSource {
  std::string data_dir;    // BEAT2 layout (smplxflame_30/, wave16k/, ...).
  std::string motion_npz;  // One clip: motion npz ...
  std::string audio;       // ... and its audio (any format libsndfile reads).
  std::string textgrid;    // Optional labels of that clip.
  std::string sem;
  // Fraction of every clip used for training; the rest is held out. With a
  // directory and train_fraction = 1, the held-out data is `eval_split`.
  double train_fraction = 1.0;
  // End of the held-out range when clips are split: frames [train_fraction,
  // held_out_end_fraction) are held out. Below 1 it makes a validation
  // split that leaves the clips' tails (the test data) untouched.
  double held_out_end_fraction = 1.0;
  std::string train_split = "train";
  std::string eval_split = "test";
  std::vector<int> speakers;  // BEAT2 speaker ids to keep; empty = all.
  int max_clips = 0;          // 0 = no limit (per split).

  absl::Status Validate() const;
};

// Opens the training range (`held_out` false) or the held-out range.
// Errors from the dataset loader pass through; INVALID_ARGUMENT for a
// source that names no data.
absl::StatusOr<data::Beat2Dataset> OpenDataset(const DataSource& source, bool held_out);

// The model's speaker list from the training clips: one entry per distinct
// BEAT2 speaker id, in increasing id order, named from the clip ids
// ("2_scott_0_1_1" -> "scott"); has_default_style false until training
// fills the default styles.
std::vector<model::SpeakerEntry> SpeakersOf(const data::Beat2Dataset& dataset);

// Mean and standard deviation of every feature dimension over all frames
// of `dataset` (used when no BEAT2 statistics are given). The std is
// clamped as Normalizer::FromMeanStd does.
absl::StatusOr<motion::Normalizer> NormalizerFromData(const data::Beat2Dataset& dataset);

// Which label-dependent losses the data supports, and why not. A value type.
struct LabelCoverage {
  int num_clips = 0;
  int clips_with_text = 0;     // TextGrid found (phonemes and words).
  int clips_with_phones = 0;   // ... and at least one phone label.
  int clips_with_sem = 0;      // sem file found.
  int num_speakers = 0;
  // Per model speaker and body part (motion::BodyPart), the seconds of
  // motion that captured the part (the model card's data table).
  std::vector<std::array<double, motion::kNumBodyParts>> seconds_of_speaker_part;
  bool phoneme_loss() const { return clips_with_phones > 0; }
  // psi learns the sem categories where a clip has them, otherwise the
  // motion-activity classes (TrainingClip::activity_class), so its routing
  // and the speech encoder it reads always have a training signal.
  bool semantic_loss() const { return num_clips > 0; }
  // InfoNCE needs same-speaker positives and other-speaker negatives.
  bool contrastive_loss() const { return num_speakers >= 2; }
};

// One clip ready for training: normalised features and aligned inputs.
// A value type.
struct TrainingClip {
  std::string id;
  int speaker_index = 0;  // Into the model config's speakers.
  int num_frames = 0;
  std::vector<float> features;        // num_frames x 421, normalised.
  std::vector<float> audio_features;  // num_frames x audio::kFrameFeatureDims.
  int64_t first_mel_frame = 0;        // Absolute 100 Hz row of mel_frames[0].
  int begin_frame = 0;                // Source frame of frame 0.
  // The parts its source captured (data::Beat2Clip::part_known); losses
  // skip the others.
  std::array<bool, motion::kNumBodyParts> part_known{true, true, true, true};
  std::vector<float> mel_frames;      // 100 Hz log-mel rows (x 80).
  bool has_text = false;
  bool has_sem = false;
  std::vector<int32_t> word_ids;      // Per frame: model::HashWord id, 0 = none.
  std::vector<int16_t> phones;        // Per frame, -1 = none.
  std::vector<int8_t> sem_category;   // Per frame, -1 = none.
  std::vector<float> sem_intensity;   // Per frame, 0 where none.
  // Per frame the motion-activity class in [0, kActivityClasses): the
  // quintile, among all frames of the clip's speaker in this set, of the
  // upper body's and hands' mean joint speed (forward kinematics, smoothed
  // over kActivitySmoothingFrames). 0 is the calmest fifth. What psi learns
  // for clips without sem labels (a proxy, named so in the model card).
  std::vector<int8_t> activity_class;
};

inline constexpr int kActivityClasses = 5;
inline constexpr int kActivitySmoothingFrames = 9;

// A training window: `frames` frames of clip `clip` from `start`.
struct WindowRef {
  int clip = 0;
  int start = 0;
};

// Labels of one window at the token rate (frames / downsample tokens).
// A value type.
struct TokenLabels {
  std::vector<int64_t> phones;          // Most frequent phone of the token's frames, -1 = none.
  // tokens x classes, multi-hot of the sem categories present or, for a clip
  // without sem labels, one-hot of the token's activity class (the class of
  // the mean activity of its frames' classes, rounded).
  std::vector<float> semantic_targets;
  std::vector<uint8_t> semantic_valid;  // Per token: 1 when it has a target.
  std::vector<float> intensity;         // Mean sem intensity of the token's frames.
};

// The 100 Hz mel rows of frames [start, start + frames) of `clip`: exactly
// frames * 100 / 30 rows from the first row frame `start` owns, as the
// serving engine cuts a window's rows; rows past the clip stay zero.
std::vector<float> ClipMelRows(const TrainingClip& clip, int start, int frames);

// The normalised training data. Immutable after Create: thread-safe.
class TrainingSet {
 public:
  // Normalises `dataset` with `normalizer` and maps its speakers to
  // `config.speakers` (every clip's speaker must be listed). Windows are
  // config.window_frames long at `stride_frames`. INVALID_ARGUMENT when no
  // clip is long enough for a window or a speaker is unknown.
  static absl::StatusOr<TrainingSet> Create(const data::Beat2Dataset& dataset,
                                            const motion::Normalizer& normalizer,
                                            const model::ModelConfig& config, int stride_frames);
  // The same with clips shorter than a window kept (they give no window)
  // and no error when no window exists; for evaluation data.
  static absl::StatusOr<TrainingSet> CreateForEvaluation(const data::Beat2Dataset& dataset,
                                                         const motion::Normalizer& normalizer,
                                                         const model::ModelConfig& config, int stride_frames);

  const std::vector<TrainingClip>& clips() const { return clips_; }
  const std::vector<WindowRef>& windows() const { return windows_; }
  const LabelCoverage& coverage() const { return coverage_; }
  int window_frames() const { return window_frames_; }
  int downsample() const { return downsample_; }
  int tokens_per_window() const { return window_frames_ / downsample_; }
  // Windows whose clip has speaker `speaker_index`.
  const std::vector<int>& WindowsOfSpeaker(int speaker_index) const;
  // ... and whose clip captured `part`.
  const std::vector<int>& WindowsOfSpeaker(int speaker_index, motion::BodyPart part) const;

  // Token-rate labels of window `window`.
  TokenLabels Labels(int window, int num_semantic_classes) const;
  // ClipMelRows of window `window`.
  std::vector<float> WindowMel(int window) const;

 private:
  TrainingSet() = default;
  static absl::StatusOr<TrainingSet> Build(const data::Beat2Dataset& dataset, const motion::Normalizer& normalizer,
                                           const model::ModelConfig& config, int stride_frames,
                                           bool require_windows);

  std::vector<TrainingClip> clips_;
  std::vector<WindowRef> windows_;
  std::vector<std::vector<int>> windows_of_speaker_;
  std::vector<std::array<std::vector<int>, motion::kNumBodyParts>> windows_of_speaker_part_;
  LabelCoverage coverage_;
  int window_frames_ = 128;
  int downsample_ = 4;
};

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_TRAINING_SET_H_
