// BEAT2 semantic gesture annotations (sem/<id>.txt): a header-less TSV of
// name, start (s), end (s), duration (s), score, keywords. Each row becomes
// one of PersonaGest's 5 categories and an intensity (docs/data.md):
//   category: from the name when it says beat/deictic/iconic/metaphoric,
//     else from BEAT's 10-level scale, level = round(score * 10): 0 none,
//     1 beat, 2-4 deictic, 5-7 iconic, 8-10 metaphoric;
//   intensity = score, in [0, 1].
// Per frame (t = i / 30) the first row with start <= t <= end applies; other
// frames are "no gesture" with intensity 0.
#ifndef PERSONA_CORE_DATA_SEM_FILE_H_
#define PERSONA_CORE_DATA_SEM_FILE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace persona::data {

enum class SemanticCategory : int8_t { kNoGesture = 0, kBeat = 1, kDeictic = 2, kIconic = 3, kMetaphoric = 4 };
inline constexpr int kNumSemanticCategories = 5;

// "nogesture", "beat", "deictic", "iconic", "metaphoric".
const char* SemanticCategoryName(SemanticCategory category);

// The category of a row, by the rule in the file comment.
SemanticCategory CategoryFor(absl::string_view name, double score);

// One annotated gesture. A value type.
struct SemSegment {
  std::string name;
  double start_s = 0;
  double end_s = 0;
  double score = 0;
  std::string keywords;
  SemanticCategory category = SemanticCategory::kNoGesture;
};

// Parses a sem file. Blank lines are skipped; a row with fewer than 5
// fields, a non-numeric or non-finite time or score, end < start, or a
// score outside [0, 1] is INVALID_ARGUMENT naming `name` and the line.
absl::StatusOr<std::vector<SemSegment>> ParseSemFile(absl::string_view text, absl::string_view name);
absl::StatusOr<std::vector<SemSegment>> ReadSemFile(const std::string& path);

// Per-frame semantic labels (category and intensity per frame). A value type.
struct SemFrameLabels {
  std::vector<int8_t> category;  // SemanticCategory values.
  std::vector<float> intensity;  // In [0, 1].
};
// Labels for `num_frames` frames at `frame_rate_hz` (see the file comment).
SemFrameLabels FrameSemantics(const std::vector<SemSegment>& segments, int num_frames, int frame_rate_hz);

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_SEM_FILE_H_
