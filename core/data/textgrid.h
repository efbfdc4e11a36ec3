// Praat TextGrid files (as Montreal Forced Aligner writes BEAT2's word and
// phone alignments): the long ("ooTextFile" with labels) and short text
// formats, UTF-8 or UTF-16 with a byte-order mark, interval and point tiers.
// Per-frame lookup follows the BEAT2 loaders: frame i at t = i / 30 takes
// the first interval with xmin <= t <= xmax; an empty mark is silence.
#ifndef PERSONA_CORE_DATA_TEXTGRID_H_
#define PERSONA_CORE_DATA_TEXTGRID_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace persona::data {

// One labelled interval in seconds (in a point tier, a point with xmin ==
// xmax). A value type.
struct TextGridInterval {
  double xmin = 0;
  double xmax = 0;
  std::string text;
};

// A tier: "IntervalTier" or "TextTier" (points). A value type.
struct TextGridTier {
  std::string name;
  bool is_interval_tier = true;
  double xmin = 0;
  double xmax = 0;
  std::vector<TextGridInterval> intervals;

  // Index of the first interval with xmin <= t <= xmax, or -1.
  int IntervalAt(double t) const;
};

// A parsed TextGrid. A value type; not synchronised.
struct TextGrid {
  double xmin = 0;
  double xmax = 0;
  std::vector<TextGridTier> tiers;

  // The tier called `name` (case-insensitive), or nullptr.
  const TextGridTier* FindTier(absl::string_view name) const;
};

// Parses a TextGrid in the long or short text format. INVALID_ARGUMENT for
// malformed input, the message naming `name`, the line and the problem
// (a missing value, a count larger than the data, xmin > xmax, times not
// finite, an unknown tier class).
absl::StatusOr<TextGrid> ParseTextGrid(absl::string_view text, absl::string_view name);
// Reads and parses a TextGrid file.
absl::StatusOr<TextGrid> ReadTextGridFile(const std::string& path);

// Writes `grid` in the long text format (what Praat and MFA write).
std::string SerializeTextGrid(const TextGrid& grid);

// For each of `num_frames` frames at `frame_rate_hz`, the mark of the first
// interval covering t = i / rate ("" for silence); frames no interval covers
// get `uncovered`.
std::vector<std::string> FrameLabels(const TextGridTier& tier, int num_frames, int frame_rate_hz,
                                     const std::string& uncovered = "");

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_TEXTGRID_H_
