#include "core/data/sem_file.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

namespace persona::data {
namespace {

// Scores are written with one decimal; allow rounding noise at the ends.
constexpr double kScoreTolerance = 1e-6;

}  // namespace

const char* SemanticCategoryName(SemanticCategory category) {
  switch (category) {
    case SemanticCategory::kNoGesture:
      return "nogesture";
    case SemanticCategory::kBeat:
      return "beat";
    case SemanticCategory::kDeictic:
      return "deictic";
    case SemanticCategory::kIconic:
      return "iconic";
    case SemanticCategory::kMetaphoric:
      return "metaphoric";
  }
  return "";
}

SemanticCategory CategoryFor(absl::string_view name, double score) {
  const std::string lower = absl::AsciiStrToLower(name);
  if (absl::StrContains(lower, "metaphoric")) return SemanticCategory::kMetaphoric;
  if (absl::StrContains(lower, "iconic")) return SemanticCategory::kIconic;
  if (absl::StrContains(lower, "deictic")) return SemanticCategory::kDeictic;
  if (absl::StrContains(lower, "beat")) return SemanticCategory::kBeat;
  const long level = std::lround(score * 10.0);
  if (level <= 0) return SemanticCategory::kNoGesture;
  if (level == 1) return SemanticCategory::kBeat;
  if (level <= 4) return SemanticCategory::kDeictic;
  if (level <= 7) return SemanticCategory::kIconic;
  return SemanticCategory::kMetaphoric;
}

absl::StatusOr<std::vector<SemSegment>> ParseSemFile(absl::string_view text, absl::string_view name) {
  std::vector<SemSegment> segments;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    if (absl::EndsWith(line, "\r")) line.remove_suffix(1);
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    const std::vector<absl::string_view> fields = absl::StrSplit(line, '\t');
    auto error = [&](absl::string_view problem) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": line ", line_number, ": ", problem));
    };
    if (fields.size() < 5) {
      return error(absl::StrCat("has ", fields.size(),
                                " tab-separated fields, expected name, start, end, duration, score[, keywords]"));
    }
    SemSegment segment;
    segment.name = std::string(absl::StripAsciiWhitespace(fields[0]));
    double duration = 0;
    const char* labels[] = {"start", "end", "duration", "score"};
    double* targets[] = {&segment.start_s, &segment.end_s, &duration, &segment.score};
    for (int k = 0; k < 4; ++k) {
      if (!absl::SimpleAtod(absl::StripAsciiWhitespace(fields[k + 1]), targets[k]) || !std::isfinite(*targets[k])) {
        return error(absl::StrCat(labels[k], " '", fields[k + 1], "' is not a finite number"));
      }
    }
    if (segment.end_s < segment.start_s) {
      return error(absl::StrCat("end ", segment.end_s, " is before start ", segment.start_s));
    }
    if (segment.score < -kScoreTolerance || segment.score > 1 + kScoreTolerance) {
      return error(absl::StrCat("score ", segment.score, " is outside [0, 1]"));
    }
    segment.score = std::clamp(segment.score, 0.0, 1.0);
    if (fields.size() > 5) segment.keywords = std::string(absl::StripAsciiWhitespace(fields[5]));
    segment.category = CategoryFor(segment.name, segment.score);
    segments.push_back(std::move(segment));
  }
  return segments;
}

absl::StatusOr<std::vector<SemSegment>> ReadSemFile(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  return ParseSemFile(text, path);
}

SemFrameLabels FrameSemantics(const std::vector<SemSegment>& segments, int num_frames, int frame_rate_hz) {
  SemFrameLabels labels;
  const size_t frames = static_cast<size_t>(std::max(0, num_frames));
  labels.category.assign(frames, static_cast<int8_t>(SemanticCategory::kNoGesture));
  labels.intensity.assign(frames, 0.0f);
  if (frame_rate_hz <= 0) return labels;
  for (size_t i = 0; i < frames; ++i) {
    const double t = static_cast<double>(i) / frame_rate_hz;
    for (const SemSegment& segment : segments) {
      if (segment.start_s <= t && t <= segment.end_s) {
        labels.category[i] = static_cast<int8_t>(segment.category);
        labels.intensity[i] = static_cast<float>(segment.score);
        break;
      }
    }
  }
  return labels;
}

}  // namespace persona::data
