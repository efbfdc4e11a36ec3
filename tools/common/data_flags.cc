#include "tools/common/data_flags.h"

#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

ABSL_FLAG(std::string, data, "",
          "BEAT2 directory (smplxflame_30/, wave16k/, textgrid/, sem/, train_test_split.csv)");
ABSL_FLAG(std::string, motion, "", "One clip's BEAT2 motion npz (instead of --data)");
ABSL_FLAG(std::string, audio, "", "That clip's audio file");
ABSL_FLAG(std::string, textgrid, "", "That clip's TextGrid (optional; without it the phoneme loss is off)");
ABSL_FLAG(std::string, sem, "", "That clip's sem file (optional; without it the semantic loss is off)");
ABSL_FLAG(double, train_fraction, -1,
          "Training share of each clip; the tail is held out (default 0.8 for one clip, 1 for --data)");
ABSL_FLAG(std::string, speakers, "", "Comma-separated BEAT2 speaker ids to keep (default all)");

namespace persona::tools {

absl::StatusOr<train::DataSource> DataSourceFromFlags() {
  train::DataSource source;
  source.data_dir = absl::GetFlag(FLAGS_data);
  source.motion_npz = absl::GetFlag(FLAGS_motion);
  source.audio = absl::GetFlag(FLAGS_audio);
  source.textgrid = absl::GetFlag(FLAGS_textgrid);
  source.sem = absl::GetFlag(FLAGS_sem);
  const double fraction = absl::GetFlag(FLAGS_train_fraction);
  source.train_fraction = fraction > 0 ? fraction : (source.motion_npz.empty() ? 1.0 : 0.8);
  for (absl::string_view id : absl::StrSplit(absl::GetFlag(FLAGS_speakers), ',', absl::SkipEmpty())) {
    int speaker = 0;
    if (!absl::SimpleAtoi(id, &speaker)) {
      return absl::InvalidArgumentError(absl::StrCat("--speakers: '", id, "' is not a speaker id"));
    }
    source.speakers.push_back(speaker);
  }
  return source;
}

}  // namespace persona::tools
