#include "core/audio/resampler.h"

#include <samplerate.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace persona::audio {
namespace {

constexpr int kConverter = SRC_SINC_MEDIUM_QUALITY;
constexpr int kMinRateHz = 1000;
constexpr int kMaxRateHz = 384000;
// Input is fed to libsamplerate in blocks of at most this many samples.
constexpr int64_t kBlockSamples = 4096;

}  // namespace

absl::StatusOr<std::unique_ptr<StreamingResampler>> StreamingResampler::Create(int input_rate_hz,
                                                                               int output_rate_hz) {
  for (int rate : {input_rate_hz, output_rate_hz}) {
    if (rate < kMinRateHz || rate > kMaxRateHz) {
      return absl::InvalidArgumentError(
          absl::StrCat("resampler: sample rate ", rate, " Hz is outside [", kMinRateHz, ", ", kMaxRateHz, "]"));
    }
  }
  SRC_STATE* state = nullptr;
  if (input_rate_hz != output_rate_hz) {
    int error = 0;
    state = src_new(kConverter, /*channels=*/1, &error);
    if (state == nullptr) {
      return absl::InternalError(absl::StrCat("resampler: src_new failed: ", src_strerror(error)));
    }
  }
  return std::unique_ptr<StreamingResampler>(new StreamingResampler(input_rate_hz, output_rate_hz, state));
}

StreamingResampler::StreamingResampler(int input_rate_hz, int output_rate_hz, SRC_STATE* state)
    : input_rate_hz_(input_rate_hz), output_rate_hz_(output_rate_hz), state_(state) {}

StreamingResampler::~StreamingResampler() {
  if (state_ != nullptr) src_delete(state_);
}

void StreamingResampler::Reset() {
  if (state_ != nullptr) src_reset(state_);
  converted_.clear();
  input_samples_ = 0;
  output_samples_ = 0;
  flushed_ = false;
}

int64_t StreamingResampler::TargetLength(int64_t input_samples) const {
  // Round half up, in integers: (2 n out + in) / (2 in).
  return (2 * input_samples * output_rate_hz_ + input_rate_hz_) / (2 * static_cast<int64_t>(input_rate_hz_));
}

absl::Status StreamingResampler::Convert(absl::Span<const float> input, bool end_of_input) {
  const double ratio = static_cast<double>(output_rate_hz_) / input_rate_hz_;
  size_t offset = 0;
  // With end_of_input, libsamplerate drains its filter over several calls
  // and reports completion by producing nothing.
  while (true) {
    const long block = static_cast<long>(std::min<int64_t>(kBlockSamples, input.size() - offset));
    scratch_.resize(static_cast<size_t>(block * ratio) + 256);
    SRC_DATA data;
    data.data_in = input.data() + offset;
    data.input_frames = block;
    data.data_out = scratch_.data();
    data.output_frames = static_cast<long>(scratch_.size());
    data.end_of_input = end_of_input ? 1 : 0;
    data.src_ratio = ratio;
    const int error = src_process(state_, &data);
    if (error != 0) return absl::InternalError(absl::StrCat("resampler: ", src_strerror(error)));
    converted_.insert(converted_.end(), scratch_.begin(), scratch_.begin() + data.output_frames_gen);
    offset += static_cast<size_t>(data.input_frames_used);
    if (offset >= input.size() && (!end_of_input || data.output_frames_gen == 0)) break;
    if (data.input_frames_used == 0 && data.output_frames_gen == 0 && !end_of_input) break;
  }
  return absl::OkStatus();
}

void StreamingResampler::Emit(std::vector<float>* output) {
  const int64_t allowed = std::max<int64_t>(0, TargetLength(input_samples_) - output_samples_);
  const int64_t n = std::min<int64_t>(allowed, static_cast<int64_t>(converted_.size()));
  output->insert(output->end(), converted_.begin(), converted_.begin() + n);
  converted_.erase(converted_.begin(), converted_.begin() + n);
  output_samples_ += n;
}

absl::Status StreamingResampler::Process(absl::Span<const float> input, std::vector<float>* output) {
  if (flushed_) return absl::FailedPreconditionError("resampler: Process() after Flush()");
  input_samples_ += static_cast<int64_t>(input.size());
  if (state_ == nullptr) {
    output->insert(output->end(), input.begin(), input.end());
    output_samples_ += static_cast<int64_t>(input.size());
    return absl::OkStatus();
  }
  PERSONA_RETURN_IF_ERROR(Convert(input, /*end_of_input=*/false));
  Emit(output);
  return absl::OkStatus();
}

absl::Status StreamingResampler::Flush(std::vector<float>* output) {
  if (flushed_) return absl::OkStatus();
  flushed_ = true;
  if (state_ == nullptr) return absl::OkStatus();
  PERSONA_RETURN_IF_ERROR(Convert({}, /*end_of_input=*/true));
  Emit(output);
  // The converter's tail rarely lands exactly on the rounded length.
  const int64_t missing = TargetLength(input_samples_) - output_samples_;
  if (missing > 0) {
    output->insert(output->end(), static_cast<size_t>(missing), 0.0f);
    output_samples_ += missing;
  }
  converted_.clear();
  return absl::OkStatus();
}

absl::StatusOr<std::vector<float>> Resample(absl::Span<const float> input, int input_rate_hz, int output_rate_hz) {
  if (input_rate_hz == output_rate_hz) return std::vector<float>(input.begin(), input.end());
  PERSONA_ASSIGN_OR_RETURN(auto resampler, StreamingResampler::Create(input_rate_hz, output_rate_hz));
  std::vector<float> output;
  output.reserve(static_cast<size_t>(static_cast<double>(input.size()) * output_rate_hz / input_rate_hz) + 16);
  PERSONA_RETURN_IF_ERROR(resampler->Process(input, &output));
  PERSONA_RETURN_IF_ERROR(resampler->Flush(&output));
  return output;
}

}  // namespace persona::audio
