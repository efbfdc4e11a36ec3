#include "core/data/textgrid.h"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"
#include "core/util/utf8.h"

namespace persona::data {
namespace {

// The long format is the short one with labels ("xmin = ", "item [1]:",
// "intervals: size = ") around the same values, so both reduce to one
// stream of value tokens: numbers, quoted strings and <flags>. This is how
// Praat itself reads text files.
struct Token {
  enum Kind { kNumber, kString, kFlag } kind;
  std::string text;
  int line;
};

// Praat writes UTF-16 (with a byte-order mark) when a file holds
// non-ASCII text; MFA writes UTF-8, sometimes with a BOM.
absl::StatusOr<std::string> ToUtf8(absl::string_view text, absl::string_view name) {
  if (absl::StartsWith(text, "\xEF\xBB\xBF")) return std::string(text.substr(3));
  const bool little = absl::StartsWith(text, "\xFF\xFE");
  const bool big = absl::StartsWith(text, "\xFE\xFF");
  if (!little && !big) return std::string(text);
  if (text.size() % 2 != 0) return absl::InvalidArgumentError(absl::StrCat(name, ": truncated UTF-16 text"));
  std::string out;
  out.reserve(text.size() / 2);
  for (size_t i = 2; i + 1 < text.size(); i += 2) {
    const uint8_t a = static_cast<uint8_t>(text[i]), b = static_cast<uint8_t>(text[i + 1]);
    uint32_t unit = little ? (a | (b << 8)) : ((a << 8) | b);
    if (unit >= 0xD800 && unit <= 0xDBFF && i + 3 < text.size()) {
      const uint8_t c = static_cast<uint8_t>(text[i + 2]), d = static_cast<uint8_t>(text[i + 3]);
      const uint32_t low = little ? (c | (d << 8)) : ((c << 8) | d);
      if (low >= 0xDC00 && low <= 0xDFFF) {
        unit = 0x10000 + ((unit - 0xD800) << 10) + (low - 0xDC00);
        i += 2;
      } else {
        unit = 0xFFFD;
      }
    } else if (unit >= 0xD800 && unit <= 0xDFFF) {
      unit = 0xFFFD;
    }
    AppendUtf8(unit, &out);
  }
  return out;
}

absl::StatusOr<std::vector<Token>> Tokenize(absl::string_view text, absl::string_view name) {
  std::vector<Token> tokens;
  int line = 1;
  size_t i = 0;
  while (i < text.size()) {
    const char c = text[i];
    if (c == '\n') {
      ++line;
      ++i;
    } else if (c == '"') {
      // A string; "" inside is an escaped quote. Strings may span lines.
      const int start_line = line;
      std::string value;
      ++i;
      while (true) {
        if (i >= text.size()) {
          return absl::InvalidArgumentError(
              absl::StrCat(name, ": line ", start_line, ": unterminated string"));
        }
        if (text[i] == '"') {
          if (i + 1 < text.size() && text[i + 1] == '"') {
            value.push_back('"');
            i += 2;
            continue;
          }
          ++i;
          break;
        }
        if (text[i] == '\n') ++line;
        value.push_back(text[i++]);
      }
      tokens.push_back({Token::kString, std::move(value), start_line});
    } else if (c == '<') {
      const size_t end = text.find('>', i);
      if (end == absl::string_view::npos) {
        return absl::InvalidArgumentError(absl::StrCat(name, ": line ", line, ": unterminated <flag>"));
      }
      tokens.push_back({Token::kFlag, std::string(text.substr(i + 1, end - i - 1)), line});
      i = end + 1;
    } else if (c == '[') {
      // "item [1]:" and "intervals [3]:" are labels, not values.
      while (i < text.size() && text[i] != ']' && text[i] != '\n') ++i;
      if (i < text.size() && text[i] == ']') ++i;
    } else if (c == '!') {
      while (i < text.size() && text[i] != '\n') ++i;  // A comment.
    } else if (absl::ascii_isdigit(static_cast<unsigned char>(c)) || c == '-' || c == '+' || c == '.') {
      const size_t start = i;
      while (i < text.size() && (absl::ascii_isalnum(static_cast<unsigned char>(text[i])) || text[i] == '.' ||
                                 text[i] == '-' || text[i] == '+')) {
        ++i;
      }
      tokens.push_back({Token::kNumber, std::string(text.substr(start, i - start)), line});
    } else if (absl::ascii_isalpha(static_cast<unsigned char>(c)) || c == '_') {
      // A label such as "xmin" or "intervals"; labels never start values.
      while (i < text.size() && (absl::ascii_isalnum(static_cast<unsigned char>(text[i])) || text[i] == '_' ||
                                 text[i] == '?')) {
        ++i;
      }
    } else {
      ++i;  // Whitespace, '=', ':'.
    }
  }
  return tokens;
}

class TokenReader {
 public:
  TokenReader(const std::vector<Token>& tokens, absl::string_view name) : tokens_(tokens), name_(name) {}

  size_t remaining() const { return tokens_.size() - position_; }

  absl::Status Error(absl::string_view problem) const {
    const int line = position_ < tokens_.size() ? tokens_[position_].line
                                                : (tokens_.empty() ? 1 : tokens_.back().line);
    return absl::InvalidArgumentError(absl::StrCat(name_, ": line ", line, ": ", problem));
  }

  absl::StatusOr<std::string> String(absl::string_view what) {
    if (position_ >= tokens_.size()) return Error(absl::StrCat("file ends before ", what));
    const Token& token = tokens_[position_];
    if (token.kind != Token::kString) return Error(absl::StrCat("expected ", what, " as a quoted string"));
    ++position_;
    return token.text;
  }

  absl::StatusOr<double> Number(absl::string_view what) {
    if (position_ >= tokens_.size()) return Error(absl::StrCat("file ends before ", what));
    const Token& token = tokens_[position_];
    double value = 0;
    if (token.kind != Token::kNumber || !absl::SimpleAtod(token.text, &value) || !std::isfinite(value)) {
      return Error(absl::StrCat("expected ", what, " as a finite number, got '", token.text, "'"));
    }
    ++position_;
    return value;
  }

  // A count that the remaining tokens can hold `tokens_each` times.
  absl::StatusOr<int> Count(absl::string_view what, int tokens_each) {
    PERSONA_ASSIGN_OR_RETURN(double value, Number(what));
    if (value < 0 || value != std::floor(value) || value * tokens_each > static_cast<double>(remaining())) {
      --position_;
      return Error(absl::StrCat(what, " ", value, " is not a count the file can hold"));
    }
    return static_cast<int>(value);
  }

  // Skips an optional <flag> such as <exists>; false if it says <absent>.
  bool OptionalFlag() {
    if (position_ < tokens_.size() && tokens_[position_].kind == Token::kFlag) {
      return tokens_[position_++].text != "absent";
    }
    return true;
  }

 private:
  const std::vector<Token>& tokens_;
  absl::string_view name_;
  size_t position_ = 0;
};

absl::Status CheckRange(TokenReader& reader, double xmin, double xmax, absl::string_view what) {
  if (xmin > xmax) return reader.Error(absl::StrCat(what, " has xmin ", xmin, " > xmax ", xmax));
  return absl::OkStatus();
}

std::string Quote(absl::string_view text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out.push_back('"');
    out.push_back(c);
  }
  out.push_back('"');
  return out;
}

}  // namespace

int TextGridTier::IntervalAt(double t) const {
  for (size_t i = 0; i < intervals.size(); ++i) {
    if (intervals[i].xmin <= t && t <= intervals[i].xmax) return static_cast<int>(i);
  }
  return -1;
}

const TextGridTier* TextGrid::FindTier(absl::string_view name) const {
  for (const TextGridTier& tier : tiers) {
    if (absl::EqualsIgnoreCase(tier.name, name)) return &tier;
  }
  return nullptr;
}

absl::StatusOr<TextGrid> ParseTextGrid(absl::string_view raw_text, absl::string_view name) {
  PERSONA_ASSIGN_OR_RETURN(std::string text, ToUtf8(raw_text, name));
  PERSONA_ASSIGN_OR_RETURN(std::vector<Token> tokens, Tokenize(text, name));
  TokenReader reader(tokens, name);
  PERSONA_ASSIGN_OR_RETURN(std::string file_type, reader.String("the file type"));
  PERSONA_ASSIGN_OR_RETURN(std::string object_class, reader.String("the object class"));
  if (file_type != "ooTextFile" || object_class != "TextGrid") {
    return absl::InvalidArgumentError(absl::StrCat(name, ": not a TextGrid text file (file type '", file_type,
                                                   "', object class '", object_class, "')"));
  }
  TextGrid grid;
  PERSONA_ASSIGN_OR_RETURN(grid.xmin, reader.Number("the TextGrid xmin"));
  PERSONA_ASSIGN_OR_RETURN(grid.xmax, reader.Number("the TextGrid xmax"));
  PERSONA_RETURN_IF_ERROR(CheckRange(reader, grid.xmin, grid.xmax, "the TextGrid"));
  if (!reader.OptionalFlag()) return grid;  // "tiers? <absent>": no tiers.
  PERSONA_ASSIGN_OR_RETURN(const int num_tiers, reader.Count("the tier count", 5));
  grid.tiers.resize(num_tiers);
  for (int t = 0; t < num_tiers; ++t) {
    TextGridTier& tier = grid.tiers[t];
    PERSONA_ASSIGN_OR_RETURN(std::string tier_class, reader.String("the tier class"));
    if (tier_class != "IntervalTier" && tier_class != "TextTier") {
      return reader.Error(absl::StrCat("unknown tier class '", tier_class, "'"));
    }
    tier.is_interval_tier = tier_class == "IntervalTier";
    PERSONA_ASSIGN_OR_RETURN(tier.name, reader.String("the tier name"));
    PERSONA_ASSIGN_OR_RETURN(tier.xmin, reader.Number("the tier xmin"));
    PERSONA_ASSIGN_OR_RETURN(tier.xmax, reader.Number("the tier xmax"));
    PERSONA_RETURN_IF_ERROR(CheckRange(reader, tier.xmin, tier.xmax, absl::StrCat("tier '", tier.name, "'")));
    const int values_each = tier.is_interval_tier ? 3 : 2;
    PERSONA_ASSIGN_OR_RETURN(const int count, reader.Count("the interval count", values_each));
    tier.intervals.resize(count);
    for (int i = 0; i < count; ++i) {
      TextGridInterval& interval = tier.intervals[i];
      PERSONA_ASSIGN_OR_RETURN(interval.xmin, reader.Number("an interval xmin"));
      if (tier.is_interval_tier) {
        PERSONA_ASSIGN_OR_RETURN(interval.xmax, reader.Number("an interval xmax"));
        PERSONA_RETURN_IF_ERROR(CheckRange(reader, interval.xmin, interval.xmax,
                                           absl::StrCat("interval ", i + 1, " of tier '", tier.name, "'")));
      } else {
        interval.xmax = interval.xmin;
      }
      PERSONA_ASSIGN_OR_RETURN(interval.text, reader.String("an interval text"));
    }
  }
  return grid;
}

absl::StatusOr<TextGrid> ReadTextGridFile(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  return ParseTextGrid(text, path);
}

std::string SerializeTextGrid(const TextGrid& grid) {
  std::string out = "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n";
  absl::StrAppendFormat(&out, "xmin = %.17g \nxmax = %.17g \ntiers? <exists> \nsize = %d \nitem []: \n", grid.xmin,
                        grid.xmax, static_cast<int>(grid.tiers.size()));
  for (size_t t = 0; t < grid.tiers.size(); ++t) {
    const TextGridTier& tier = grid.tiers[t];
    absl::StrAppendFormat(&out, "    item [%d]:\n        class = %s \n        name = %s \n", t + 1,
                          tier.is_interval_tier ? "\"IntervalTier\"" : "\"TextTier\"", Quote(tier.name));
    absl::StrAppendFormat(&out, "        xmin = %.17g \n        xmax = %.17g \n", tier.xmin, tier.xmax);
    absl::StrAppendFormat(&out, "        %s: size = %d \n", tier.is_interval_tier ? "intervals" : "points",
                          static_cast<int>(tier.intervals.size()));
    for (size_t i = 0; i < tier.intervals.size(); ++i) {
      const TextGridInterval& interval = tier.intervals[i];
      if (tier.is_interval_tier) {
        absl::StrAppendFormat(&out,
                              "        intervals [%d]:\n            xmin = %.17g \n            xmax = %.17g \n"
                              "            text = %s \n",
                              i + 1, interval.xmin, interval.xmax, Quote(interval.text));
      } else {
        absl::StrAppendFormat(&out, "        points [%d]:\n            number = %.17g \n            mark = %s \n",
                              i + 1, interval.xmin, Quote(interval.text));
      }
    }
  }
  return out;
}

std::vector<std::string> FrameLabels(const TextGridTier& tier, int num_frames, int frame_rate_hz,
                                     const std::string& uncovered) {
  std::vector<std::string> labels(static_cast<size_t>(std::max(0, num_frames)), uncovered);
  if (frame_rate_hz <= 0) return labels;
  // Frame times increase, so intervals that end before t can be skipped for
  // good; from there the first interval containing t is the first match.
  // When intervals are sorted by xmin (as Praat keeps them), the scan also
  // stops at the first interval that starts after t.
  size_t cursor = 0;
  const size_t n = tier.intervals.size();
  bool sorted = true;
  for (size_t k = 1; k < n && sorted; ++k) sorted = tier.intervals[k - 1].xmin <= tier.intervals[k].xmin;
  for (int i = 0; i < num_frames; ++i) {
    const double t = static_cast<double>(i) / frame_rate_hz;
    while (cursor < n && tier.intervals[cursor].xmax < t) ++cursor;
    for (size_t k = cursor; k < n; ++k) {
      if (sorted && tier.intervals[k].xmin > t) break;
      if (tier.intervals[k].xmin <= t && t <= tier.intervals[k].xmax) {
        labels[i] = tier.intervals[k].text;
        break;
      }
    }
  }
  return labels;
}

}  // namespace persona::data
