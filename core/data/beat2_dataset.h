// BEAT2 clips for training and evaluation: motion features, aligned audio
// features, speaker id and per-frame text and semantic labels, plus the
// 128-frame training windows.
//
// A BEAT2 directory holds smplxflame_30/<id>.npz, wave16k/<id>.wav,
// textgrid/<id>.TextGrid, sem/<id>.txt and train_test_split.csv (id,type).
// Missing TextGrid or sem files are listed in the report and the clip's
// has_text / has_sem flag is false with labels -1: labels are never faked,
// so the trainer disables those losses for such clips.
#ifndef PERSONA_CORE_DATA_BEAT2_DATASET_H_
#define PERSONA_CORE_DATA_BEAT2_DATASET_H_

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/audio/features.h"
#include "core/motion/body_parts.h"
#include "core/motion/motion_clip.h"

namespace persona::data {

// What to load. Defaults load the whole training split.
struct Beat2DatasetOptions {
  // "train", "val", "test" or "additional"; "" loads every row of the csv.
  std::string split = "train";
  // Speaker ids (the first field of the clip id) to keep; empty keeps all.
  std::vector<int> speakers;
  // Load at most this many clips (in csv order); 0 = no limit.
  int max_clips = 0;
  // Keep frames [round(begin_fraction T), round(end_fraction T)) of each
  // clip of T frames: e.g. 0.0-0.8 to train and 0.8-1.0 to evaluate on one
  // clip. Must satisfy 0 <= begin < end <= 1.
  double begin_fraction = 0.0;
  double end_fraction = 1.0;
  // Keep Beat2Clip::motion's per-frame arrays (features are always kept).
  bool keep_raw_motion = true;
  // Keep the 100 Hz log-mel rows.
  bool keep_mel_frames = true;
};

// One loaded clip, trimmed to the shorter of motion and audio and to the
// options' frame range. A value type.
struct Beat2Clip {
  std::string id;       // "2_scott_0_1_1".
  int speaker_id = 0;   // First field of the id (BEAT2 numbers from 1).
  int begin_frame = 0;  // Frame of the source files that frame 0 here is.
  int num_frames = 0;
  // The parts its source captured (motion::CapturedParts of the whole npz):
  // an imported clip (TalkSHOW hands, BVH face) rests exactly in the parts
  // its source lacks, and nothing may learn from those.
  std::array<bool, motion::kNumBodyParts> part_known{true, true, true, true};

  // The clip's frames of the source motion; poses/expressions/trans are
  // empty when !keep_raw_motion (betas, model and gender are kept).
  motion::MotionClip motion;
  // Un-normalised 421-d motion features (motion::Normalizer normalises).
  motion::FeatureSequence features;
  // x/z of the first frame, to turn features back into a clip.
  motion::TranslationOrigin origin;

  // Audio features per motion frame (num_frames * audio::kFrameFeatureDims).
  std::vector<float> audio_features;
  // 100 Hz log-mel rows of these frames (audio::kNumMels each): rows
  // [first_mel_frame, first_mel_frame + num_mel_frames) of the source,
  // the rows frames [begin_frame, begin_frame + num_frames) own.
  int64_t first_mel_frame = 0;
  int64_t num_mel_frames = 0;
  std::vector<float> mel_frames;

  bool has_text = false;           // A TextGrid was found.
  std::vector<int32_t> word_ids;   // Per frame: Beat2Dataset::vocabulary() index, 0 = silence, -1 = none.
  std::vector<int16_t> phones;     // Per frame: PhoneIndex(), -1 = none or unknown label.
  bool has_sem = false;            // A sem file was found.
  std::vector<int8_t> sem_category;  // Per frame: SemanticCategory, -1 = none.
  std::vector<float> sem_intensity;  // Per frame: in [0, 1], 0 where none.

  const float* AudioFrame(int t) const { return audio_features.data() + static_cast<size_t>(t) * audio::kFrameFeatureDims; }
  // Mel rows [first, last) (indices into mel_frames) owned by this clip's
  // frames [frame_begin, frame_end).
  std::pair<int64_t, int64_t> MelRowsOfFrames(int frame_begin, int frame_end) const;
};

// A training window: `num_frames` frames of clip `clip` from `start_frame`
// (clip frame indices). A value type.
struct WindowRef {
  int clip = 0;
  int start_frame = 0;
  int num_frames = 0;
};

// What loading found missing or adjusted. A value type.
struct Beat2LoadReport {
  int clips_listed = 0;  // Split rows selected by split and speaker.
  int clips_loaded = 0;
  std::vector<std::string> missing_motion;    // Listed clips skipped: no npz.
  std::vector<std::string> missing_audio;     // Listed clips skipped: no wav.
  std::vector<std::string> missing_textgrid;  // Loaded with has_text = false.
  std::vector<std::string> missing_sem;       // Loaded with has_sem = false.
  std::vector<std::string> textgrid_without_phones;  // Phones -1 throughout.
  int64_t frames_trimmed = 0;  // Frames dropped where motion and audio lengths differ.
  int64_t unknown_phone_frames = 0;  // Frames whose phone label PhoneIndex() does not know.

  // One line per category that is not empty, for logs.
  std::string Summary() const;
};

// Loaded clips. Immutable after Open: thread-safe for concurrent readers.
class Beat2Dataset {
 public:
  // Loads the clips of `root` selected by `options`. NOT_FOUND when the
  // split csv is missing or no listed clip could be loaded;
  // INVALID_ARGUMENT (naming the file) for a malformed csv, npz, wav,
  // TextGrid or sem file, or bad options.
  static absl::StatusOr<Beat2Dataset> Open(const std::string& root, const Beat2DatasetOptions& options);

  // The files of one clip: motion npz and audio required, TextGrid and sem
  // optional (empty = absent). `id` defaults to the npz's file name without
  // ".npz". A value type.
  struct ClipFiles {
    std::string motion_npz;
    std::string audio;
    std::string textgrid;
    std::string sem;
    std::string id;
  };
  // A one-clip dataset from explicit files, e.g. the real fixture npz + wav.
  // Missing TextGrid / sem give labels -1 and are reported. options.split
  // and options.speakers are ignored; the frame range applies.
  static absl::StatusOr<Beat2Dataset> OpenClip(const ClipFiles& files, const Beat2DatasetOptions& options);

  const std::vector<Beat2Clip>& clips() const { return clips_; }
  const Beat2LoadReport& report() const { return report_; }
  // Word strings by id; vocabulary()[0] is "" (silence).
  const std::vector<std::string>& vocabulary() const { return vocabulary_; }
  // Id of `word`, or -1 if no clip uses it.
  int WordId(absl::string_view word) const;
  // Sorted distinct speaker ids of the clips.
  std::vector<int> SpeakerIds() const;

  // Windows of `window_frames` frames every `stride_frames` in every clip
  // (starts 0, stride, ... while the window fits). Clips shorter than a
  // window give none.
  std::vector<WindowRef> Windows(int window_frames = 128, int stride_frames = 20) const;

 private:
  Beat2Dataset() = default;
  absl::Status LoadClip(const std::string& id, const ClipFiles& files, const Beat2DatasetOptions& options);
  int InternWord(const std::string& word);

  std::vector<Beat2Clip> clips_;
  Beat2LoadReport report_;
  std::vector<std::string> vocabulary_;
  std::map<std::string, int, std::less<>> word_ids_;
};

// One row of a BEAT2 train_test_split.csv. A value type.
struct SplitRow {
  std::string id;
  std::string type;
};
// Parses the csv (header with 'id' and 'type' columns, any order).
// INVALID_ARGUMENT naming `name` and the line for a bad header or row.
absl::StatusOr<std::vector<SplitRow>> ParseSplitCsv(absl::string_view text, absl::string_view name);

// The speaker id of a BEAT2 clip id ("2_scott_0_1_1" -> 2).
absl::StatusOr<int> SpeakerIdOf(absl::string_view clip_id);

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_BEAT2_DATASET_H_
