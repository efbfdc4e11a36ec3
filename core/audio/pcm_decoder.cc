#include "core/audio/pcm_decoder.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/audio/audio_file.h"

namespace persona::audio {
namespace {

constexpr int kMaxChannels = 64;

float DecodeSample(PcmEncoding encoding, const char* bytes) {
  if (encoding == PcmEncoding::kS16le) {
    const int16_t value = static_cast<int16_t>(static_cast<uint16_t>(static_cast<unsigned char>(bytes[0])) |
                                               (static_cast<uint16_t>(static_cast<unsigned char>(bytes[1])) << 8));
    return static_cast<float>(value) * (1.0f / 32768.0f);
  }
  uint32_t bits = 0;
  for (int i = 0; i < 4; ++i) bits |= static_cast<uint32_t>(static_cast<unsigned char>(bytes[i])) << (8 * i);
  float value;
  std::memcpy(&value, &bits, sizeof(value));
  return value;
}

}  // namespace

const char* PcmEncodingName(PcmEncoding encoding) {
  return encoding == PcmEncoding::kS16le ? "s16le" : "f32le";
}

PcmDecoder::PcmDecoder(PcmEncoding encoding, int num_channels, std::string name)
    : encoding_(encoding),
      num_channels_(num_channels),
      bytes_per_sample_(encoding == PcmEncoding::kS16le ? 2 : 4),
      name_(std::move(name)) {}

absl::Status PcmDecoder::Decode(absl::string_view bytes, std::vector<float>* mono_out) {
  if (num_channels_ < 1 || num_channels_ > kMaxChannels) {
    return absl::InvalidArgumentError(
        absl::StrCat(name_, ": unsupported channel count ", num_channels_, " (1 to ", kMaxChannels, ")"));
  }
  const size_t frame_bytes = static_cast<size_t>(bytes_per_frame());
  // Complete the held partial frame first; the rest decodes straight from
  // `bytes`, so large chunks are not copied. While the held frame stays
  // incomplete, `take` consumes all of `bytes` and `rest` is empty.
  std::string head;
  size_t take = 0;
  if (!pending_.empty()) {
    take = std::min(bytes.size(), frame_bytes - pending_.size());
    head = pending_;
    head.append(bytes.data(), take);
  }
  const bool head_complete = head.size() == frame_bytes;
  const absl::string_view rest = bytes.substr(take);
  const size_t rest_frames = rest.size() / frame_bytes;
  const size_t frames = (head_complete ? 1 : 0) + rest_frames;

  interleaved_.resize(frames * num_channels_);
  size_t sample = 0;
  auto decode_frames = [&](const char* data, size_t count) -> absl::Status {
    for (size_t i = 0; i < count * num_channels_; ++i) {
      const float value = DecodeSample(encoding_, data + i * bytes_per_sample_);
      if (!std::isfinite(value)) {
        return absl::InvalidArgumentError(absl::StrCat(
            name_, ": ", PcmEncodingName(encoding_), " sample ", (frames_decoded_ * num_channels_ + sample),
            " is ", value));
      }
      interleaved_[sample++] = value;
    }
    return absl::OkStatus();
  };
  if (head_complete) {
    if (absl::Status status = decode_frames(head.data(), 1); !status.ok()) return status;
  }
  if (absl::Status status = decode_frames(rest.data(), rest_frames); !status.ok()) return status;

  // Commit: nothing above changed the decoder's state or the output.
  if (!head.empty() && !head_complete) {
    pending_ = std::move(head);
  } else {
    pending_.assign(rest.data() + rest_frames * frame_bytes, rest.size() - rest_frames * frame_bytes);
  }
  const size_t old_size = mono_out->size();
  mono_out->resize(old_size + frames);
  if (frames > 0) DownmixInterleaved(interleaved_.data(), static_cast<int64_t>(frames), num_channels_,
                                     mono_out->data() + old_size);
  frames_decoded_ += static_cast<int64_t>(frames);
  return absl::OkStatus();
}

absl::Status PcmDecoder::Finish() {
  const size_t leftover = pending_.size();
  pending_.clear();
  frames_decoded_ = 0;
  if (leftover != 0) {
    return absl::InvalidArgumentError(absl::StrCat(name_, ": ", PcmEncodingName(encoding_), " stream ended with ",
                                                   leftover, " byte(s) of a partial frame (", bytes_per_frame(),
                                                   " bytes per frame)"));
  }
  return absl::OkStatus();
}

}  // namespace persona::audio
