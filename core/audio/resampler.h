// Sample-rate conversion with libsamplerate, streaming or one-shot.
//
// Converter: SRC_SINC_MEDIUM_QUALITY (see docs/data.md for the measured
// cost): 121 dB SNR and a passband to 90% of the output Nyquist, i.e.
// 7.2 kHz at 16 kHz, which keeps all of speech's energy that the 80-band
// log-mel front end can use; SINC_BEST adds 24 dB and 7% bandwidth for
// several times the CPU per stream. Equal rates pass samples through
// untouched.
//
// Frame accounting is exact: after Flush() the stream has produced exactly
// round(N * out / in) samples for N input samples (the converter's tail is
// trimmed or zero-padded to that count), and never more than
// round(n * out / in) after any prefix of n samples.
#ifndef PERSONA_CORE_AUDIO_RESAMPLER_H_
#define PERSONA_CORE_AUDIO_RESAMPLER_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

struct SRC_STATE_tag;

namespace persona::audio {

// A mono resampling stream. Not thread-safe: one per audio stream.
class StreamingResampler {
 public:
  // INVALID_ARGUMENT unless both rates are in [1000, 384000] Hz.
  static absl::StatusOr<std::unique_ptr<StreamingResampler>> Create(int input_rate_hz, int output_rate_hz);
  ~StreamingResampler();
  StreamingResampler(const StreamingResampler&) = delete;
  StreamingResampler& operator=(const StreamingResampler&) = delete;

  // Converts `input` and appends the samples that are ready to `output`.
  // FAILED_PRECONDITION after Flush() (until Reset()); INTERNAL if
  // libsamplerate fails.
  absl::Status Process(absl::Span<const float> input, std::vector<float>* output);
  // Ends the stream: appends the remaining samples, so that the total is
  // exactly round(N * out / in).
  absl::Status Flush(std::vector<float>* output);
  // Starts a new stream.
  void Reset();

  int input_rate_hz() const { return input_rate_hz_; }
  int output_rate_hz() const { return output_rate_hz_; }
  int64_t input_samples() const { return input_samples_; }
  int64_t output_samples() const { return output_samples_; }

 private:
  StreamingResampler(int input_rate_hz, int output_rate_hz, SRC_STATE_tag* state);
  // round(n * out / in).
  int64_t TargetLength(int64_t input_samples) const;
  absl::Status Convert(absl::Span<const float> input, bool end_of_input);
  // Moves converted samples to `output`, never past TargetLength(input_samples_).
  void Emit(std::vector<float>* output);

  const int input_rate_hz_;
  const int output_rate_hz_;
  SRC_STATE_tag* state_;  // Owned; null when the rates are equal.
  std::vector<float> converted_;  // Produced but not yet emitted.
  std::vector<float> scratch_;
  int64_t input_samples_ = 0;
  int64_t output_samples_ = 0;
  bool flushed_ = false;
};

// One-shot conversion of a whole signal; the result has round(N * out / in)
// samples.
absl::StatusOr<std::vector<float>> Resample(absl::Span<const float> input, int input_rate_hz, int output_rate_hz);

}  // namespace persona::audio

#endif  // PERSONA_CORE_AUDIO_RESAMPLER_H_
