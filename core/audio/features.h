// The audio front end: 16 kHz speech -> per-motion-frame features at 30 fps
// (log-mel, onset strength, RMS energy) and Whisper-style 100 Hz log-mel
// rows, computed incrementally so that a stream gives exactly the features
// of the same audio processed offline.
//
// Log-mel follows Whisper (400-point periodic Hann window, hop 160, power
// spectrum, 80 slaney-normalised mel filters = librosa.filters.mel(sr=16000,
// n_fft=400, n_mels=80), log10 of max(mel, 1e-10), floor at max - 8, then
// (x + 4) / 4) with two streaming changes, documented in docs/data.md:
//   * frame n is centred at sample 160 n and samples outside the audio are
//     zero (Whisper reflect-pads the clip's edges);
//   * "max" is the running maximum over the rows computed so far, including
//     the current one (Whisper takes it over the whole 30 s window, which a
//     stream cannot know yet).
//
// Alignment is sample-exact: motion frame t covers samples
// [ceil(1600 t / 3), ceil(1600 (t + 1) / 3)) and owns the mel rows whose
// centres fall in that span (3 or 4 rows). Per motion frame the features
// are: the mean of those log-mel rows (80), onset strength = the maximum
// over those rows of the spectral flux (mean over bands of
// max(0, row[n] - row[n-1]), 0 for row 0), and the RMS of the frame's exact
// samples (zero past the end of the audio).
#ifndef PERSONA_CORE_AUDIO_FEATURES_H_
#define PERSONA_CORE_AUDIO_FEATURES_H_

#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/types/span.h"

namespace persona::audio {

inline constexpr int kSampleRateHz = 16000;
inline constexpr int kFftSize = 400;
inline constexpr int kNumFftBins = kFftSize / 2 + 1;  // 201
inline constexpr int kHopSamples = 160;
inline constexpr int kNumMels = 80;
inline constexpr int kMelFrameRateHz = kSampleRateHz / kHopSamples;  // 100
inline constexpr int kMotionFrameRateHz = 30;
// Per motion frame: 80 log-mel, onset strength, RMS.
inline constexpr int kFrameFeatureDims = kNumMels + 2;
inline constexpr int kOnsetFeature = kNumMels;
inline constexpr int kRmsFeature = kNumMels + 1;

// Motion frames for N samples at 16 kHz: round(30 N / 16000), so D seconds
// give round(30 D) frames.
int64_t NumMotionFrames(int64_t num_samples_16k);
// First sample of motion frame t: ceil(1600 t / 3).
int64_t MotionFrameStartSample(int64_t frame);
// The motion frame that owns mel row n: floor(3 n / 10).
int64_t MotionFrameOfMelFrame(int64_t mel_frame);
// The first mel row motion frame t owns: ceil(10 t / 3). Frame t owns rows
// [FirstMelFrameOf(t), FirstMelFrameOf(t + 1)).
int64_t FirstMelFrameOf(int64_t motion_frame);
// Mel rows the extractor holds after Finish() for N samples: the rows the
// motion frames own, plus any whose whole window lies inside the audio.
int64_t NumMelFrames(int64_t num_samples_16k);

// The mel filterbank, kNumMels rows of kNumFftBins weights (row-major).
const std::vector<float>& MelFilterbank();

// librosa.filters.mel(sr=sample_rate_hz, n_fft=fft_size, n_mels=num_mels)
// (fmin 0, fmax sr/2, Slaney scale and area norm): num_mels rows of
// fft_size / 2 + 1 weights. MelFilterbank() is (16000, 400, 80).
std::vector<float> SlaneyMelFilterbank(int sample_rate_hz, int fft_size, int num_mels);

// FFTW's planner is not thread-safe; every FFTW plan creation or
// destruction in the process must hold this mutex.
absl::Mutex& FftwPlannerMutex();

// Offline features of a whole signal. A value type.
struct FrameFeatures {
  int64_t num_frames = 0;
  std::vector<float> values;  // num_frames * kFrameFeatureDims.
  int64_t num_mel_frames = 0;
  std::vector<float> mel_frames;  // num_mel_frames * kNumMels, 100 Hz.

  const float* Frame(int64_t t) const { return values.data() + t * kFrameFeatureDims; }
  const float* MelFrame(int64_t n) const { return mel_frames.data() + n * kNumMels; }
};

// Features of `samples_16k` (mono, 16 kHz), equal to streaming them through
// a StreamingFeatureExtractor in any chunking. INVALID_ARGUMENT for NaN/Inf
// samples.
absl::StatusOr<FrameFeatures> ComputeFeatures(absl::Span<const float> samples_16k);

// Where a stream's features can be computed again from: the extractor's
// state at the start of motion frame `frame`. An extractor resumed there and
// given the stream's audio from ResumeSample(frame) on computes exactly the
// features the original did for frame `frame` and after (a session resumed
// after a reconnect, engine/session_checkpoint.h). A value type.
struct FeatureResumePoint {
  int64_t frame = 0;
  // The running maximum of the log10 mel energies over every row before
  // the frame's first (-inf at frame 0).
  float running_max_log10 = -std::numeric_limits<float>::infinity();
  // The scaled log-mel row before the frame's first (kNumMels; zeros at
  // frame 0): the spectral flux of that first row is taken against it.
  std::vector<float> previous_row = std::vector<float>(kNumMels, 0.0f);
};

// The first 16 kHz sample an extractor resumed at motion frame `frame`
// reads: the start of the frame or of its first mel row's window.
int64_t ResumeSample(int64_t frame);

// Incremental feature extraction for one stream. Features become final as
// soon as the audio they depend on has arrived (motion frame t at most
// 200 samples, 12.5 ms, after its span ends). Retained frames can be dropped to bound memory for
// long streams; indices stay absolute. Not thread-safe: one per stream.
// Samples must be finite (PcmDecoder and ReadAudioFile ensure it).
class StreamingFeatureExtractor {
 public:
  StreamingFeatureExtractor();
  // Continues a stream from `point`: the next sample pushed is the stream's
  // sample ResumeSample(point.frame), and frames before point.frame are
  // never computed.
  explicit StreamingFeatureExtractor(const FeatureResumePoint& point);
  ~StreamingFeatureExtractor();
  StreamingFeatureExtractor(StreamingFeatureExtractor&&) noexcept;
  StreamingFeatureExtractor& operator=(StreamingFeatureExtractor&&) noexcept;

  // Appends 16 kHz mono samples and computes every feature they complete.
  // Ignored after Finish().
  void Push(absl::Span<const float> samples_16k);
  // No more audio: completes the frames covering the tail (zero-padded), so
  // that num_frames_ready() == NumMotionFrames(total_samples()).
  void Finish();

  int64_t total_samples() const { return total_samples_; }
  bool finished() const { return finished_; }

  // Motion frames whose features are final: frames [0, num_frames_ready()).
  int64_t num_frames_ready() const { return next_frame_; }
  // Retained frames [first_retained_frame(), num_frames_ready()), row-major.
  const std::vector<float>& frame_features() const { return frames_; }
  int64_t first_retained_frame() const { return first_retained_frame_; }
  // Features of retained frame t (kFrameFeatureDims values), or nullptr.
  const float* Frame(int64_t t) const;
  // Drops retained frames before `frame` (no-op for frames already dropped).
  void DiscardFramesBefore(int64_t frame);
  // The features digital silence gets at frame t of this stream: every
  // log-mel band at the floor the extractor applied there (the running
  // maximum - 8, as Whisper), no onset, no energy. Windows padded past the
  // end of the audio (or before its start) with these look like the
  // stream's own pauses, not like a stream silent from its start (whose
  // floor sits 6-8 decades lower). t is clamped to the retained frames;
  // before any frame, digital silence's own floor.
  std::vector<float> SilenceFeaturesAt(int64_t t) const;

  // The state at the start of `frame` (see FeatureResumePoint).
  // FAILED_PRECONDITION unless frame 0, or frame - 1 is computed and it and
  // its last mel row are still retained.
  absl::StatusOr<FeatureResumePoint> ResumePointAt(int64_t frame) const;

  // The same for the 100 Hz log-mel rows (kNumMels values each).
  int64_t num_mel_frames_ready() const { return next_mel_; }
  const std::vector<float>& mel_frames() const { return mels_; }
  int64_t first_retained_mel_frame() const { return first_retained_mel_; }
  const float* MelFrame(int64_t n) const;
  void DiscardMelFramesBefore(int64_t mel_frame);

  // The retained frames and mel rows as FrameFeatures (all of them when
  // nothing was discarded, as after an offline pass).
  FrameFeatures RetainedFeatures() const;

 private:
  struct FftBuffers;

  // Computes mel row next_mel_ from the buffered samples (zero outside).
  void ComputeMelFrame();
  // Appends motion frame next_frame_ from the accumulated rows.
  void FinalizeMotionFrame();
  // Computes all rows and frames that total_samples_ (or, once finished,
  // the end of the audio) allows, then trims the sample buffer.
  void Advance();
  float SampleAt(int64_t index) const;

  std::unique_ptr<FftBuffers> fft_;
  std::vector<float> samples_;  // Samples [samples_start_, total_samples_).
  int64_t samples_start_ = 0;
  int64_t total_samples_ = 0;
  bool finished_ = false;

  float running_max_log10_;
  std::vector<float> previous_row_;
  // Rows of motion frame next_frame_ seen so far.
  std::vector<float> row_sum_;
  int rows_in_frame_ = 0;
  float max_flux_ = 0.0f;

  int64_t next_mel_ = 0;
  int64_t next_frame_ = 0;
  std::vector<float> mels_;
  int64_t first_retained_mel_ = 0;
  std::vector<float> frames_;
  // Per retained frame, the running maximum after its last row (its floor
  // is this - 8).
  std::vector<float> frame_running_max_;
  int64_t first_retained_frame_ = 0;
};

}  // namespace persona::audio

#endif  // PERSONA_CORE_AUDIO_FEATURES_H_
