#include "core/audio/features.h"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/base/const_init.h"
#include "absl/strings/str_cat.h"

namespace persona::audio {
namespace {

constexpr int kHalfWindow = kFftSize / 2;
constexpr float kLogFloorRange = 8.0f;  // Whisper: max(log_spec, max - 8).
constexpr float kSilenceEnergy = 1e-10f;  // Whisper's clamp of the mel energy ...
constexpr float kSilenceLog10 = -10.0f;   // ... in log10.

// Whisper's scaling of a clamped log10 mel value.
float ScaledLogMel(float log10_value) { return (std::max(log10_value, kSilenceLog10) + 4.0f) / 4.0f; }

ABSL_CONST_INIT absl::Mutex g_fftw_planner_mutex(absl::kConstInit);

// Slaney's mel scale, as librosa (htk=False): linear below 1 kHz, then
// logarithmic with 27 steps per factor 6.4.
double HzToMel(double hz) {
  constexpr double kFSp = 200.0 / 3.0;
  const double log_step = std::log(6.4) / 27.0;
  return hz < 1000.0 ? hz / kFSp : 15.0 + std::log(hz / 1000.0) / log_step;
}

double MelToHz(double mel) {
  constexpr double kFSp = 200.0 / 3.0;
  const double log_step = std::log(6.4) / 27.0;
  return mel < 15.0 ? kFSp * mel : 1000.0 * std::exp(log_step * (mel - 15.0));
}

}  // namespace

std::vector<float> SlaneyMelFilterbank(int sample_rate_hz, int fft_size, int num_mels) {
  // librosa.filters.mel(sr, n_fft, n_mels, fmin=0, fmax=sr/2, htk=False,
  // norm='slaney'), computed in double and stored as float.
  const int bins = fft_size / 2 + 1;
  std::vector<double> mel_hz(num_mels + 2);
  const double mel_max = HzToMel(sample_rate_hz / 2.0);
  for (int i = 0; i < num_mels + 2; ++i) mel_hz[i] = MelToHz(mel_max * i / (num_mels + 1));
  std::vector<float> weights(static_cast<size_t>(num_mels) * bins, 0.0f);
  for (int m = 0; m < num_mels; ++m) {
    const double lower_width = mel_hz[m + 1] - mel_hz[m];
    const double upper_width = mel_hz[m + 2] - mel_hz[m + 1];
    const double area_norm = 2.0 / (mel_hz[m + 2] - mel_hz[m]);
    for (int k = 0; k < bins; ++k) {
      const double hz = static_cast<double>(k) * sample_rate_hz / fft_size;
      const double rising = (hz - mel_hz[m]) / lower_width;
      const double falling = (mel_hz[m + 2] - hz) / upper_width;
      weights[static_cast<size_t>(m) * bins + k] =
          static_cast<float>(std::max(0.0, std::min(rising, falling)) * area_norm);
    }
  }
  return weights;
}

namespace {

// The filterbank's nonzero runs: each band covers a few bins.
struct MelBand {
  int first_bin = 0;
  std::vector<float> weights;
};

const std::vector<MelBand>& SparseMelBands() {
  static const std::vector<MelBand>* const bands = [] {
    auto* result = new std::vector<MelBand>(kNumMels);
    const std::vector<float>& dense = MelFilterbank();
    for (int m = 0; m < kNumMels; ++m) {
      const float* row = &dense[static_cast<size_t>(m) * kNumFftBins];
      int first = 0, last = kNumFftBins - 1;
      while (first < kNumFftBins && row[first] == 0.0f) ++first;
      while (last >= first && row[last] == 0.0f) --last;
      (*result)[m].first_bin = std::min(first, kNumFftBins - 1);
      if (first <= last) (*result)[m].weights.assign(row + first, row + last + 1);
    }
    return result;
  }();
  return *bands;
}

// Periodic Hann, as torch.hann_window(400) in Whisper.
const std::vector<float>& HannWindow() {
  static const std::vector<float>* const window = [] {
    auto* result = new std::vector<float>(kFftSize);
    for (int i = 0; i < kFftSize; ++i) {
      (*result)[i] = static_cast<float>(0.5 - 0.5 * std::cos(2.0 * 3.14159265358979323846 * i / kFftSize));
    }
    return result;
  }();
  return *window;
}

// One plan for every extractor; executed through the new-array interface,
// which is thread-safe, on buffers from fftwf_alloc (same alignment).
fftwf_plan SharedPlan() {
  static const fftwf_plan plan = [] {
    absl::MutexLock lock(&FftwPlannerMutex());
    float* in = fftwf_alloc_real(kFftSize);
    fftwf_complex* out = fftwf_alloc_complex(kNumFftBins);
    fftwf_plan created = fftwf_plan_dft_r2c_1d(kFftSize, in, out, FFTW_ESTIMATE);
    fftwf_free(in);
    fftwf_free(out);
    return created;
  }();
  return plan;
}

// Mel rows whose whole window [160 n - 200, 160 n + 200) lies in N samples.
int64_t CompleteMelFrames(int64_t num_samples) {
  return num_samples >= kHalfWindow ? (num_samples - kHalfWindow) / kHopSamples + 1 : 0;
}

}  // namespace

int64_t NumMotionFrames(int64_t num_samples_16k) {
  if (num_samples_16k <= 0) return 0;
  // round(3 N / 1600), half up.
  return (6 * num_samples_16k + 1600) / 3200;
}

int64_t MotionFrameStartSample(int64_t frame) { return (1600 * frame + 2) / 3; }

int64_t MotionFrameOfMelFrame(int64_t mel_frame) { return 3 * mel_frame / 10; }

int64_t FirstMelFrameOf(int64_t motion_frame) { return (10 * motion_frame + 2) / 3; }

int64_t ResumeSample(int64_t frame) {
  return std::max<int64_t>(0, std::min(MotionFrameStartSample(frame), FirstMelFrameOf(frame) * kHopSamples - kHalfWindow));
}

int64_t NumMelFrames(int64_t num_samples_16k) {
  return std::max(FirstMelFrameOf(NumMotionFrames(num_samples_16k)), CompleteMelFrames(num_samples_16k));
}

const std::vector<float>& MelFilterbank() {
  static const std::vector<float>* const filterbank = new std::vector<float>(SlaneyMelFilterbank(kSampleRateHz, kFftSize, kNumMels));
  return *filterbank;
}

absl::Mutex& FftwPlannerMutex() { return g_fftw_planner_mutex; }

struct StreamingFeatureExtractor::FftBuffers {
  FftBuffers() : in(fftwf_alloc_real(kFftSize)), out(fftwf_alloc_complex(kNumFftBins)) {}
  ~FftBuffers() {
    fftwf_free(in);
    fftwf_free(out);
  }
  FftBuffers(const FftBuffers&) = delete;
  FftBuffers& operator=(const FftBuffers&) = delete;

  float* in;
  fftwf_complex* out;
  float power[kNumFftBins];
  float row[kNumMels];
};

StreamingFeatureExtractor::StreamingFeatureExtractor()
    : fft_(std::make_unique<FftBuffers>()),
      running_max_log10_(-std::numeric_limits<float>::infinity()),
      previous_row_(kNumMels, 0.0f),
      row_sum_(kNumMels, 0.0f) {
  SharedPlan();  // Plan before any stream needs it.
}

StreamingFeatureExtractor::StreamingFeatureExtractor(const FeatureResumePoint& point)
    : StreamingFeatureExtractor() {
  running_max_log10_ = point.running_max_log10;
  previous_row_ = point.previous_row;
  previous_row_.resize(kNumMels, 0.0f);
  next_frame_ = first_retained_frame_ = point.frame;
  next_mel_ = first_retained_mel_ = FirstMelFrameOf(point.frame);
  samples_start_ = total_samples_ = ResumeSample(point.frame);
}

StreamingFeatureExtractor::~StreamingFeatureExtractor() = default;
StreamingFeatureExtractor::StreamingFeatureExtractor(StreamingFeatureExtractor&&) noexcept = default;
StreamingFeatureExtractor& StreamingFeatureExtractor::operator=(StreamingFeatureExtractor&&) noexcept = default;

float StreamingFeatureExtractor::SampleAt(int64_t index) const {
  if (index < samples_start_ || index >= total_samples_) return 0.0f;
  return samples_[static_cast<size_t>(index - samples_start_)];
}

void StreamingFeatureExtractor::ComputeMelFrame() {
  const std::vector<float>& window = HannWindow();
  const int64_t first_sample = next_mel_ * kHopSamples - kHalfWindow;
  for (int i = 0; i < kFftSize; ++i) fft_->in[i] = SampleAt(first_sample + i) * window[i];
  fftwf_execute_dft_r2c(SharedPlan(), fft_->in, fft_->out);
  for (int k = 0; k < kNumFftBins; ++k) {
    fft_->power[k] = fft_->out[k][0] * fft_->out[k][0] + fft_->out[k][1] * fft_->out[k][1];
  }
  float row_max = -std::numeric_limits<float>::infinity();
  const std::vector<MelBand>& bands = SparseMelBands();
  for (int m = 0; m < kNumMels; ++m) {
    float energy = 0.0f;
    const MelBand& band = bands[m];
    for (size_t k = 0; k < band.weights.size(); ++k) energy += band.weights[k] * fft_->power[band.first_bin + k];
    fft_->row[m] = std::log10(std::max(energy, kSilenceEnergy));
    row_max = std::max(row_max, fft_->row[m]);
  }
  running_max_log10_ = std::max(running_max_log10_, row_max);
  const float floor = running_max_log10_ - kLogFloorRange;
  float flux = 0.0f;
  const size_t old_size = mels_.size();
  mels_.resize(old_size + kNumMels);
  float* row = &mels_[old_size];
  for (int m = 0; m < kNumMels; ++m) {
    row[m] = ScaledLogMel(std::max(fft_->row[m], floor));
    if (next_mel_ > 0) flux += std::max(0.0f, row[m] - previous_row_[m]);
    previous_row_[m] = row[m];
    row_sum_[m] += row[m];
  }
  flux /= kNumMels;
  max_flux_ = rows_in_frame_ == 0 ? flux : std::max(max_flux_, flux);
  ++rows_in_frame_;
  ++next_mel_;
}

void StreamingFeatureExtractor::FinalizeMotionFrame() {
  const size_t old_size = frames_.size();
  frames_.resize(old_size + kFrameFeatureDims);
  float* out = &frames_[old_size];
  for (int m = 0; m < kNumMels; ++m) out[m] = row_sum_[m] / static_cast<float>(rows_in_frame_);
  out[kOnsetFeature] = max_flux_;
  const int64_t begin = MotionFrameStartSample(next_frame_);
  const int64_t end = MotionFrameStartSample(next_frame_ + 1);
  double sum_squares = 0.0;
  for (int64_t i = begin; i < end; ++i) {
    const double x = SampleAt(i);
    sum_squares += x * x;
  }
  out[kRmsFeature] = static_cast<float>(std::sqrt(sum_squares / static_cast<double>(end - begin)));
  frame_running_max_.push_back(running_max_log10_);
  std::fill(row_sum_.begin(), row_sum_.end(), 0.0f);
  rows_in_frame_ = 0;
  max_flux_ = 0.0f;
  ++next_frame_;
}

void StreamingFeatureExtractor::Advance() {
  const int64_t mel_limit = finished_ ? NumMelFrames(total_samples_) : CompleteMelFrames(total_samples_);
  const int64_t frame_limit =
      finished_ ? NumMotionFrames(total_samples_) : std::numeric_limits<int64_t>::max();
  while (next_mel_ < mel_limit) {
    ComputeMelFrame();
    // A motion frame is complete with its last row; its samples end before
    // that row's window does, so the RMS span has arrived too.
    if (next_mel_ == FirstMelFrameOf(next_frame_ + 1) && next_frame_ < frame_limit) FinalizeMotionFrame();
  }
  // Keep what the next row's window and the next frame's RMS span need.
  const int64_t keep_from = std::min(MotionFrameStartSample(next_frame_), next_mel_ * kHopSamples - kHalfWindow);
  if (keep_from > samples_start_) {
    const int64_t drop = std::min<int64_t>(keep_from - samples_start_, static_cast<int64_t>(samples_.size()));
    samples_.erase(samples_.begin(), samples_.begin() + drop);
    samples_start_ += drop;
  }
}

void StreamingFeatureExtractor::Push(absl::Span<const float> samples_16k) {
  if (finished_ || samples_16k.empty()) return;
  samples_.insert(samples_.end(), samples_16k.begin(), samples_16k.end());
  total_samples_ += static_cast<int64_t>(samples_16k.size());
  Advance();
}

void StreamingFeatureExtractor::Finish() {
  if (finished_) return;
  finished_ = true;
  Advance();
}

const float* StreamingFeatureExtractor::Frame(int64_t t) const {
  if (t < first_retained_frame_ || t >= next_frame_) return nullptr;
  return &frames_[static_cast<size_t>(t - first_retained_frame_) * kFrameFeatureDims];
}

const float* StreamingFeatureExtractor::MelFrame(int64_t n) const {
  if (n < first_retained_mel_ || n >= next_mel_) return nullptr;
  return &mels_[static_cast<size_t>(n - first_retained_mel_) * kNumMels];
}

void StreamingFeatureExtractor::DiscardFramesBefore(int64_t frame) {
  frame = std::min(frame, next_frame_);
  if (frame <= first_retained_frame_) return;
  frames_.erase(frames_.begin(), frames_.begin() + (frame - first_retained_frame_) * kFrameFeatureDims);
  frame_running_max_.erase(frame_running_max_.begin(),
                           frame_running_max_.begin() + (frame - first_retained_frame_));
  first_retained_frame_ = frame;
}

std::vector<float> StreamingFeatureExtractor::SilenceFeaturesAt(int64_t t) const {
  float floor = ScaledLogMel(kSilenceLog10);
  if (!frame_running_max_.empty()) {
    const int64_t index =
        std::clamp<int64_t>(t - first_retained_frame_, 0, static_cast<int64_t>(frame_running_max_.size()) - 1);
    floor = ScaledLogMel(frame_running_max_[index] - kLogFloorRange);
  }
  std::vector<float> features(kFrameFeatureDims, 0.0f);
  std::fill_n(features.begin(), kNumMels, floor);
  return features;
}

void StreamingFeatureExtractor::DiscardMelFramesBefore(int64_t mel_frame) {
  mel_frame = std::min(mel_frame, next_mel_);
  if (mel_frame <= first_retained_mel_) return;
  mels_.erase(mels_.begin(), mels_.begin() + (mel_frame - first_retained_mel_) * kNumMels);
  first_retained_mel_ = mel_frame;
}

absl::StatusOr<FeatureResumePoint> StreamingFeatureExtractor::ResumePointAt(int64_t frame) const {
  FeatureResumePoint point;
  point.frame = frame;
  if (frame == 0) return point;
  const int64_t last_row = FirstMelFrameOf(frame) - 1;
  if (frame < 0 || frame > next_frame_ || frame - 1 < first_retained_frame_ || MelFrame(last_row) == nullptr) {
    return absl::FailedPreconditionError(absl::StrCat("no resume point at frame ", frame, ": frames [",
                                                      first_retained_frame_, ", ", next_frame_, ") are retained"));
  }
  point.running_max_log10 = frame_running_max_[static_cast<size_t>(frame - 1 - first_retained_frame_)];
  const float* row = MelFrame(last_row);
  point.previous_row.assign(row, row + kNumMels);
  return point;
}

FrameFeatures StreamingFeatureExtractor::RetainedFeatures() const {
  FrameFeatures features;
  features.num_frames = next_frame_ - first_retained_frame_;
  features.values = frames_;
  features.num_mel_frames = next_mel_ - first_retained_mel_;
  features.mel_frames = mels_;
  return features;
}

absl::StatusOr<FrameFeatures> ComputeFeatures(absl::Span<const float> samples_16k) {
  for (size_t i = 0; i < samples_16k.size(); ++i) {
    if (!std::isfinite(samples_16k[i])) {
      return absl::InvalidArgumentError(absl::StrCat("audio features: sample ", i, " is ", samples_16k[i]));
    }
  }
  StreamingFeatureExtractor extractor;
  extractor.Push(samples_16k);
  extractor.Finish();
  return extractor.RetainedFeatures();
}

}  // namespace persona::audio
