#include "core/model/gesture_model.h"

#include <cctype>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace persona::model {

absl::Status ValidateStyleClip(const motion::MotionClip& clip, absl::string_view name, int max_frames) {
  if (absl::Status valid = clip.Validate(name); !valid.ok()) return absl::InvalidArgumentError(valid.message());
  if (clip.num_frames < 4 || clip.num_frames > max_frames) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, " has ", clip.num_frames, " frames (30 fps); allowed 4..", max_frames));
  }
  return absl::OkStatus();
}

int32_t HashWord(const std::string& word, int buckets) {
  uint32_t hash = 2166136261u;  // FNV-1a 32-bit offset basis.
  for (unsigned char c : word) {
    hash ^= static_cast<uint32_t>(std::tolower(c));
    hash *= 16777619u;
  }
  return 1 + static_cast<int32_t>(hash % static_cast<uint32_t>(buckets));
}

absl::StatusOr<std::shared_ptr<const StyleCondition>> GestureModel::EncodeStyles(
    absl::Span<const StyleReference> references) {
  PERSONA_ASSIGN_OR_RETURN(std::unique_ptr<StyleEncoding> encoding, BeginStyles(references));
  bool done = false;
  while (!done) {
    PERSONA_ASSIGN_OR_RETURN(done, encoding->Advance(std::numeric_limits<int>::max()));
  }
  return encoding->Finish();
}

}  // namespace persona::model
