// A generator of small BEAT2-layout datasets for tests of the loader and
// the trainer: every folder and file type of BEAT2 (smplxflame_30/,
// wave16k/, textgrid/, sem/, train_test_split.csv) with several speakers
// and short clips. The data is synthetic but structured like the real
// thing: speech-like audio of voiced "words" whose onsets line up with
// arm strokes, speaker-specific gesture amplitude, tempo, handedness and
// pitch, jaw opening with loudness, smooth idle sway, TextGrid words and
// phones that match the audio, and sem rows whose categories scale the
// stroke size. Deterministic for a given seed.
#ifndef PERSONA_CORE_DATA_SYNTHETIC_DATASET_H_
#define PERSONA_CORE_DATA_SYNTHETIC_DATASET_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/audio/audio_file.h"

namespace persona::data {

// Options; the defaults write 3 speakers x 4 clips of 8 s (about 1 MB).
struct SyntheticDatasetOptions {
  int num_speakers = 3;       // Speaker ids 1..num_speakers.
  int clips_per_speaker = 4;  // Clip 0 is test, 1 val, the rest train (the
                              // last is "additional" when there are >= 5).
  double clip_seconds = 8.0;  // Audio length; motion has round(30 s) frames.
  uint32_t seed = 1;
  // Leave out the TextGrid / sem file of every n-th clip (0 = never), to
  // exercise the loader's missing-label handling.
  int omit_textgrid_every = 0;
  int omit_sem_every = 0;
  audio::AudioFileFormat audio_format = audio::AudioFileFormat::kWavPcm16;
};

// One generated clip, as written (for tests that check the structure).
struct SyntheticClipInfo {
  std::string id;
  std::string split;
  int speaker_id = 0;
  std::vector<double> word_onsets_s;  // Start of each spoken word.
  bool has_textgrid = false;
  bool has_sem = false;
};

// Writes the dataset into `dir` (created if needed). INVALID_ARGUMENT for
// out-of-range options; errors writing files name the file.
absl::Status WriteSyntheticBeat2Dataset(const std::string& dir, const SyntheticDatasetOptions& options,
                                        std::vector<SyntheticClipInfo>* clips = nullptr);

}  // namespace persona::data

#endif  // PERSONA_CORE_DATA_SYNTHETIC_DATASET_H_
