#include "core/data/beat2_dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <system_error>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "core/audio/audio_file.h"
#include "core/data/phonemes.h"
#include "core/data/sem_file.h"
#include "core/data/textgrid.h"
#include "core/motion/smplx_layout.h"
#include "core/util/file_io.h"
#include "core/util/log.h"
#include "core/util/status_macros.h"

namespace persona::data {
namespace {

// FrameLabels' mark for frames no interval covers; no real label has it.
const std::string kUncovered = "\x01";

bool FileExists(const std::string& path) {
  std::error_code error;
  return std::filesystem::is_regular_file(path, error);
}

template <typename T>
std::vector<T> SliceRows(const std::vector<T>& values, int64_t begin, int64_t end, int64_t row) {
  return std::vector<T>(values.begin() + begin * row, values.begin() + end * row);
}

absl::Status CheckOptions(const Beat2DatasetOptions& options) {
  if (!(options.begin_fraction >= 0.0 && options.begin_fraction < options.end_fraction &&
        options.end_fraction <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("Beat2Dataset: frame range [", options.begin_fraction, ", ",
                                                   options.end_fraction, ") is not within [0, 1]"));
  }
  if (options.max_clips < 0) return absl::InvalidArgumentError("Beat2Dataset: max_clips is negative");
  return absl::OkStatus();
}

}  // namespace

std::pair<int64_t, int64_t> Beat2Clip::MelRowsOfFrames(int frame_begin, int frame_end) const {
  return {audio::FirstMelFrameOf(begin_frame + frame_begin) - first_mel_frame,
          audio::FirstMelFrameOf(begin_frame + frame_end) - first_mel_frame};
}

std::string Beat2LoadReport::Summary() const {
  std::string out = absl::StrCat("loaded ", clips_loaded, " of ", clips_listed, " listed clips");
  auto add = [&out](absl::string_view what, const std::vector<std::string>& ids) {
    if (ids.empty()) return;
    absl::StrAppend(&out, "; ", what, " (", ids.size(), "): ", absl::StrJoin(ids, ","));
  };
  add("skipped, no motion npz", missing_motion);
  add("skipped, no audio", missing_audio);
  add("no TextGrid, text losses off", missing_textgrid);
  add("no sem file, no gesture categories", missing_sem);
  add("TextGrid without a phones tier", textgrid_without_phones);
  if (frames_trimmed > 0) absl::StrAppend(&out, "; ", frames_trimmed, " frames trimmed to the shorter of motion/audio");
  if (unknown_phone_frames > 0) absl::StrAppend(&out, "; ", unknown_phone_frames, " frames with unknown phone labels");
  return out;
}

absl::StatusOr<int> SpeakerIdOf(absl::string_view clip_id) {
  const absl::string_view first = clip_id.substr(0, clip_id.find('_'));
  int speaker = 0;
  if (!absl::SimpleAtoi(first, &speaker) || speaker < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("clip id '", clip_id, "' does not start with a speaker number (<speaker>_<name>_...)"));
  }
  return speaker;
}

absl::StatusOr<std::vector<SplitRow>> ParseSplitCsv(absl::string_view text, absl::string_view name) {
  std::vector<SplitRow> rows;
  int id_column = -1, type_column = -1, columns = 0;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty()) continue;
    std::vector<std::string> fields = absl::StrSplit(line, ',');
    for (std::string& field : fields) field = std::string(absl::StripAsciiWhitespace(field));
    if (id_column < 0) {
      for (size_t i = 0; i < fields.size(); ++i) {
        if (fields[i] == "id") id_column = static_cast<int>(i);
        if (fields[i] == "type") type_column = static_cast<int>(i);
      }
      if (id_column < 0 || type_column < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(name, ": line ", line_number, ": header lacks the 'id' and 'type' columns"));
      }
      columns = static_cast<int>(fields.size());
      continue;
    }
    if (static_cast<int>(fields.size()) != columns) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": line ", line_number, ": has ", fields.size(),
                                                     " fields, the header has ", columns));
    }
    rows.push_back({fields[id_column], fields[type_column]});
  }
  if (id_column < 0) return absl::InvalidArgumentError(absl::StrCat(name, ": empty split file"));
  return rows;
}

int Beat2Dataset::InternWord(const std::string& word) {
  auto [it, inserted] = word_ids_.emplace(word, static_cast<int>(vocabulary_.size()));
  if (inserted) vocabulary_.push_back(word);
  return it->second;
}

int Beat2Dataset::WordId(absl::string_view word) const {
  auto it = word_ids_.find(word);
  return it == word_ids_.end() ? -1 : it->second;
}

std::vector<int> Beat2Dataset::SpeakerIds() const {
  std::set<int> ids;
  for (const Beat2Clip& clip : clips_) ids.insert(clip.speaker_id);
  return std::vector<int>(ids.begin(), ids.end());
}

std::vector<WindowRef> Beat2Dataset::Windows(int window_frames, int stride_frames) const {
  std::vector<WindowRef> windows;
  if (window_frames <= 0 || stride_frames <= 0) return windows;
  for (size_t c = 0; c < clips_.size(); ++c) {
    for (int start = 0; start + window_frames <= clips_[c].num_frames; start += stride_frames) {
      windows.push_back({static_cast<int>(c), start, window_frames});
    }
  }
  return windows;
}

absl::Status Beat2Dataset::LoadClip(const std::string& id, const ClipFiles& files,
                                    const Beat2DatasetOptions& options) {
  PERSONA_ASSIGN_OR_RETURN(motion::MotionClip source, motion::ReadBeat2Npz(files.motion_npz));
  if (source.frame_rate_hz != motion::kFrameRateHz) {
    return absl::InvalidArgumentError(absl::StrCat(files.motion_npz, ": mocap_frame_rate is ",
                                                   source.frame_rate_hz, ", expected ", motion::kFrameRateHz));
  }
  PERSONA_ASSIGN_OR_RETURN(std::vector<float> samples, audio::LoadMono16k(files.audio));
  absl::StatusOr<audio::FrameFeatures> audio_features = audio::ComputeFeatures(samples);
  if (!audio_features.ok()) return Annotate(audio_features.status(), files.audio);

  const int total = static_cast<int>(std::min<int64_t>(source.num_frames, audio_features->num_frames));
  report_.frames_trimmed += std::max<int64_t>(source.num_frames, audio_features->num_frames) - total;
  const int begin = static_cast<int>(std::lround(options.begin_fraction * total));
  const int end = static_cast<int>(std::lround(options.end_fraction * total));

  Beat2Clip clip;
  clip.id = id;
  PERSONA_ASSIGN_OR_RETURN(clip.speaker_id, SpeakerIdOf(id));
  clip.begin_frame = begin;
  clip.num_frames = end - begin;
  clip.part_known = motion::CapturedParts(source);

  // Features of the whole source first: frame `begin`'s translation delta
  // is then the true delta, not the v[0] = v[1] copy.
  const motion::FeatureSequence all_features = motion::ClipToFeatures(source);
  clip.features.num_frames = clip.num_frames;
  clip.features.values = SliceRows(all_features.values, begin, end, motion::kFrameFeatureDims);
  clip.motion = motion::SliceMotionClip(source, begin, end);
  clip.origin = motion::ClipOrigin(clip.motion);
  if (!options.keep_raw_motion) {
    clip.motion.poses.clear();
    clip.motion.expressions.clear();
    clip.motion.trans.clear();
  }
  clip.audio_features = SliceRows(audio_features->values, begin, end, audio::kFrameFeatureDims);
  clip.first_mel_frame = audio::FirstMelFrameOf(begin);
  const int64_t mel_end = audio::FirstMelFrameOf(end);
  clip.num_mel_frames = mel_end - clip.first_mel_frame;
  if (options.keep_mel_frames) {
    clip.mel_frames = SliceRows(audio_features->mel_frames, clip.first_mel_frame, mel_end, audio::kNumMels);
  }

  // Labels for all `total` source frames, then the range.
  std::vector<int32_t> word_ids(total, -1);
  std::vector<int16_t> phones(total, -1);
  if (!files.textgrid.empty() && FileExists(files.textgrid)) {
    PERSONA_ASSIGN_OR_RETURN(TextGrid grid, ReadTextGridFile(files.textgrid));
    const TextGridTier* words = grid.FindTier("words");
    if (words == nullptr && !grid.tiers.empty()) words = &grid.tiers[0];
    const TextGridTier* phone_tier = grid.FindTier("phones");
    if (phone_tier == nullptr && grid.tiers.size() > 1 && words == &grid.tiers[0]) phone_tier = &grid.tiers[1];
    if (words == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(files.textgrid, ": has no tiers"));
    }
    clip.has_text = true;
    const std::vector<std::string> word_labels = FrameLabels(*words, total, motion::kFrameRateHz, kUncovered);
    for (int t = begin; t < end; ++t) {
      if (word_labels[t] != kUncovered) {
        word_ids[t] = InternWord(absl::AsciiStrToLower(absl::StripAsciiWhitespace(word_labels[t])));
      }
    }
    if (phone_tier == nullptr) {
      report_.textgrid_without_phones.push_back(id);
    } else {
      const std::vector<std::string> phone_labels = FrameLabels(*phone_tier, total, motion::kFrameRateHz, kUncovered);
      for (int t = begin; t < end; ++t) {
        if (phone_labels[t] == kUncovered) continue;
        phones[t] = static_cast<int16_t>(PhoneIndex(phone_labels[t]));
        if (phones[t] < 0) ++report_.unknown_phone_frames;
      }
    }
  } else {
    report_.missing_textgrid.push_back(id);
  }
  clip.word_ids = SliceRows(word_ids, begin, end, 1);
  clip.phones = SliceRows(phones, begin, end, 1);

  clip.sem_category.assign(clip.num_frames, -1);
  clip.sem_intensity.assign(clip.num_frames, 0.0f);
  if (!files.sem.empty() && FileExists(files.sem)) {
    PERSONA_ASSIGN_OR_RETURN(std::vector<SemSegment> segments, ReadSemFile(files.sem));
    const SemFrameLabels labels = FrameSemantics(segments, total, motion::kFrameRateHz);
    clip.has_sem = true;
    clip.sem_category = SliceRows(labels.category, begin, end, 1);
    clip.sem_intensity = SliceRows(labels.intensity, begin, end, 1);
  } else {
    report_.missing_sem.push_back(id);
  }
  clips_.push_back(std::move(clip));
  ++report_.clips_loaded;
  return absl::OkStatus();
}

absl::StatusOr<Beat2Dataset> Beat2Dataset::Open(const std::string& root, const Beat2DatasetOptions& options) {
  PERSONA_RETURN_IF_ERROR(CheckOptions(options));
  const std::string split_path = absl::StrCat(root, "/train_test_split.csv");
  PERSONA_ASSIGN_OR_RETURN(std::string split_text, ReadFileToString(split_path));
  PERSONA_ASSIGN_OR_RETURN(std::vector<SplitRow> rows, ParseSplitCsv(split_text, split_path));
  Beat2Dataset dataset;
  dataset.InternWord("");
  for (const SplitRow& row : rows) {
    if (!options.split.empty() && row.type != options.split) continue;
    absl::StatusOr<int> speaker = SpeakerIdOf(row.id);
    if (!speaker.ok()) return Annotate(speaker.status(), split_path);
    if (!options.speakers.empty() &&
        std::find(options.speakers.begin(), options.speakers.end(), *speaker) == options.speakers.end()) {
      continue;
    }
    if (options.max_clips > 0 && dataset.report_.clips_loaded >= options.max_clips) break;
    ++dataset.report_.clips_listed;
    ClipFiles files;
    files.motion_npz = absl::StrCat(root, "/smplxflame_30/", row.id, ".npz");
    files.audio = absl::StrCat(root, "/wave16k/", row.id, ".wav");
    files.textgrid = absl::StrCat(root, "/textgrid/", row.id, ".TextGrid");
    files.sem = absl::StrCat(root, "/sem/", row.id, ".txt");
    if (!FileExists(files.motion_npz)) {
      dataset.report_.missing_motion.push_back(row.id);
      continue;
    }
    if (!FileExists(files.audio)) {
      dataset.report_.missing_audio.push_back(row.id);
      continue;
    }
    PERSONA_RETURN_IF_ERROR(dataset.LoadClip(row.id, files, options));
  }
  if (dataset.clips_.empty()) {
    return absl::NotFoundError(absl::StrCat(root, ": no clips loaded for split '", options.split, "' (",
                                            dataset.report_.Summary(), ")"));
  }
  PERSONA_LOG(Info) << "BEAT2 dataset opened" << LogField("root", root) << LogField("split", options.split)
                    << LogField("report", dataset.report_.Summary());
  return dataset;
}

absl::StatusOr<Beat2Dataset> Beat2Dataset::OpenClip(const ClipFiles& files, const Beat2DatasetOptions& options) {
  PERSONA_RETURN_IF_ERROR(CheckOptions(options));
  std::string id = files.id;
  if (id.empty()) {
    id = std::string(Basename(files.motion_npz));
    if (absl::EndsWith(id, ".npz")) id.resize(id.size() - 4);
  }
  Beat2Dataset dataset;
  dataset.InternWord("");
  dataset.report_.clips_listed = 1;
  PERSONA_RETURN_IF_ERROR(dataset.LoadClip(id, files, options));
  return dataset;
}

}  // namespace persona::data
