// Audio onsets for beat consistency, re-implementing
//   librosa.onset.onset_detect(y=y, sr=16000, hop_length=512, units='time')
// with every other argument at its default (librosa 0.10), as the BC code
// of EMAGE / GestureLSM / SemTalk calls it (../shared/reference/model.md
// section 5):
//   * onset_strength: 128-band Slaney mel power spectrogram (n_fft 2048,
//     periodic Hann, centred frames zero-padded by n_fft / 2), power_to_db
//     (ref 1, amin 1e-10, top_db 80), spectral flux max(0, S[t] - S[t-1])
//     averaged over bands, shifted right by lag + n_fft / (2 hop) = 3
//     frames and trimmed to the spectrogram's length;
//   * normalised to [0, 1] (minus the minimum, over the maximum + tiny);
//   * peak_pick with pre_max = 0.03 sr // hop, post_max = 0.00 sr // hop + 1,
//     pre_avg = 0.10 sr // hop, post_avg = 0.10 sr // hop + 1,
//     wait = 0.03 sr // hop, delta = 0.07 (at 16 kHz / 512: 0, 1, 3, 4, 0).
// Torch-free; thread-safe (FFTW plans are made under the audio layer's
// planner mutex).
#ifndef PERSONA_CORE_TRAIN_ONSETS_H_
#define PERSONA_CORE_TRAIN_ONSETS_H_

#include <vector>

#include "absl/types/span.h"

namespace persona::train {

struct OnsetOptions {
  int sample_rate_hz = 16000;
  int hop_samples = 512;
  int fft_size = 2048;
  int num_mels = 128;
  double top_db = 80.0;
  double delta = 0.07;
};

// librosa.onset.onset_strength: one value per hop frame (1 + n / hop).
std::vector<float> OnsetStrength(absl::Span<const float> samples, const OnsetOptions& options = {});

// librosa.util.peak_pick (0.10's algorithm) on an envelope: frame indices.
std::vector<int> PickPeaks(absl::Span<const float> envelope, int pre_max, int post_max, int pre_avg, int post_avg,
                           double delta, int wait);

// Onset times in seconds from the start of `samples`.
std::vector<double> DetectOnsets(absl::Span<const float> samples, const OnsetOptions& options = {});

}  // namespace persona::train

#endif  // PERSONA_CORE_TRAIN_ONSETS_H_
