#include "core/train/onsets.h"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/synchronization/mutex.h"
#include "core/audio/features.h"

namespace persona::train {
namespace {

constexpr double kAmin = 1e-10;  // power_to_db's floor.

// librosa's "0.03 * sr // hop" parameters, converted by ceil to int as
// peak_pick does.
int PeakParameter(double seconds, int sample_rate_hz, int hop, int plus) {
  return static_cast<int>(std::ceil(std::floor(seconds * sample_rate_hz / hop) + plus));
}

}  // namespace

std::vector<float> OnsetStrength(absl::Span<const float> samples, const OnsetOptions& options) {
  const int n_fft = options.fft_size, hop = options.hop_samples, bins = n_fft / 2 + 1;
  const int64_t length = static_cast<int64_t>(samples.size());
  const int64_t frames = 1 + length / hop;  // Centred frames: y padded by n_fft / 2 each side.
  const std::vector<float> filters = audio::SlaneyMelFilterbank(options.sample_rate_hz, n_fft, options.num_mels);
  std::vector<double> window(n_fft);
  for (int i = 0; i < n_fft; ++i) window[i] = 0.5 - 0.5 * std::cos(2.0 * M_PI * i / n_fft);  // Periodic Hann.

  float* in = fftwf_alloc_real(n_fft);
  fftwf_complex* out = fftwf_alloc_complex(bins);
  fftwf_plan plan;
  {
    absl::MutexLock lock(&audio::FftwPlannerMutex());
    plan = fftwf_plan_dft_r2c_1d(n_fft, in, out, FFTW_ESTIMATE);
  }
  // log-power mel spectrogram, frames x mels.
  std::vector<double> db(static_cast<size_t>(frames) * options.num_mels);
  std::vector<double> power(bins);
  double max_db = -std::numeric_limits<double>::infinity();
  for (int64_t t = 0; t < frames; ++t) {
    const int64_t first = t * hop - n_fft / 2;
    for (int i = 0; i < n_fft; ++i) {
      const int64_t s = first + i;
      in[i] = static_cast<float>((s >= 0 && s < length ? samples[s] : 0.0f) * window[i]);
    }
    fftwf_execute(plan);
    for (int k = 0; k < bins; ++k) {
      power[k] = static_cast<double>(out[k][0]) * out[k][0] + static_cast<double>(out[k][1]) * out[k][1];
    }
    for (int m = 0; m < options.num_mels; ++m) {
      const float* row = filters.data() + static_cast<size_t>(m) * bins;
      double mel = 0.0;
      for (int k = 0; k < bins; ++k) mel += row[k] * power[k];
      const double value = 10.0 * std::log10(std::max(kAmin, mel));
      db[t * options.num_mels + m] = value;
      max_db = std::max(max_db, value);
    }
  }
  {
    absl::MutexLock lock(&audio::FftwPlannerMutex());
    fftwf_destroy_plan(plan);
  }
  fftwf_free(in);
  fftwf_free(out);
  for (double& value : db) value = std::max(value, max_db - options.top_db);

  // Flux with lag 1, then the shift that centres it (lag + n_fft / (2 hop)).
  const int64_t shift = 1 + n_fft / (2 * hop);
  std::vector<float> envelope(frames, 0.0f);
  for (int64_t t = 1; t < frames; ++t) {
    double flux = 0.0;
    for (int m = 0; m < options.num_mels; ++m) {
      flux += std::max(0.0, db[t * options.num_mels + m] - db[(t - 1) * options.num_mels + m]);
    }
    const int64_t target = t - 1 + shift;
    if (target < frames) envelope[target] = static_cast<float>(flux / options.num_mels);
  }
  return envelope;
}

std::vector<int> PickPeaks(absl::Span<const float> x, int pre_max, int post_max, int pre_avg, int post_avg,
                           double delta, int wait) {
  const int n = static_cast<int>(x.size());
  std::vector<int> peaks;
  if (n == 0) return peaks;
  auto window_max = [&](int begin, int end) {
    float best = -std::numeric_limits<float>::infinity();
    for (int i = std::max(0, begin); i < std::min(end, n); ++i) best = std::max(best, x[i]);
    return best;
  };
  auto window_mean = [&](int begin, int end) {
    begin = std::max(0, begin);
    end = std::min(end, n);
    double sum = 0.0;
    for (int i = begin; i < end; ++i) sum += x[i];
    return sum / std::max(1, end - begin);
  };
  // The first frame is special-cased (it has no past).
  int i = 1;
  if (x[0] >= window_max(0, post_max) && x[0] >= window_mean(0, post_avg) + delta) {
    peaks.push_back(0);
    i = wait + 1;
  }
  while (i < n) {
    if (x[i] == window_max(i - pre_max, i + post_max) && x[i] >= window_mean(i - pre_avg, i + post_avg) + delta) {
      peaks.push_back(i);
      i += wait + 1;
    } else {
      ++i;
    }
  }
  return peaks;
}

std::vector<double> DetectOnsets(absl::Span<const float> samples, const OnsetOptions& options) {
  std::vector<float> envelope = OnsetStrength(samples, options);
  std::vector<double> times;
  if (envelope.empty()) return times;
  const auto [low, high] = std::minmax_element(envelope.begin(), envelope.end());
  const float minimum = *low;
  const float range = *high - minimum;
  // No onset strength at all: librosa returns no onsets.
  if (!(range > 0)) return times;
  for (float& value : envelope) value = (value - minimum) / (range + std::numeric_limits<float>::min());
  const int sr = options.sample_rate_hz, hop = options.hop_samples;
  const std::vector<int> peaks = PickPeaks(envelope, PeakParameter(0.03, sr, hop, 0), PeakParameter(0.0, sr, hop, 1),
                                           PeakParameter(0.10, sr, hop, 0), PeakParameter(0.10, sr, hop, 1),
                                           options.delta, PeakParameter(0.03, sr, hop, 0));
  for (int frame : peaks) times.push_back(static_cast<double>(frame) * hop / sr);
  return times;
}

}  // namespace persona::train
