#include "core/audio/audio_file.h"

#include <sndfile.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <system_error>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/audio/resampler.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"

namespace persona::audio {
namespace {

constexpr int kMaxChannels = 64;
constexpr sf_count_t kReadChunkFrames = 1 << 16;
// 2^31 samples (12 h of 48 kHz stereo) keeps every index in range.
constexpr int64_t kMaxSamples = int64_t{1} << 31;

// libsndfile virtual I/O over a memory buffer: reads from `data`, or writes
// into `sink` (growing it) when `sink` is set.
struct MemoryFile {
  const char* data = nullptr;
  sf_count_t size = 0;
  sf_count_t position = 0;
  std::string* sink = nullptr;
};

sf_count_t MemoryLength(void* user) {
  auto* file = static_cast<MemoryFile*>(user);
  return file->sink != nullptr ? static_cast<sf_count_t>(file->sink->size()) : file->size;
}

sf_count_t MemorySeek(sf_count_t offset, int whence, void* user) {
  auto* file = static_cast<MemoryFile*>(user);
  sf_count_t base = 0;
  if (whence == SEEK_CUR) base = file->position;
  if (whence == SEEK_END) base = MemoryLength(user);
  const sf_count_t target = base + offset;
  if (target < 0) return -1;
  file->position = target;
  return target;
}

sf_count_t MemoryRead(void* destination, sf_count_t count, void* user) {
  auto* file = static_cast<MemoryFile*>(user);
  const sf_count_t available = std::max<sf_count_t>(0, MemoryLength(user) - file->position);
  const sf_count_t n = std::min(count, available);
  if (n <= 0) return 0;
  const char* source = file->sink != nullptr ? file->sink->data() : file->data;
  std::memcpy(destination, source + file->position, static_cast<size_t>(n));
  file->position += n;
  return n;
}

sf_count_t MemoryWrite(const void* source, sf_count_t count, void* user) {
  auto* file = static_cast<MemoryFile*>(user);
  if (file->sink == nullptr || count < 0) return 0;
  const size_t end = static_cast<size_t>(file->position + count);
  if (file->sink->size() < end) file->sink->resize(end, '\0');
  std::memcpy(file->sink->data() + file->position, source, static_cast<size_t>(count));
  file->position += count;
  return count;
}

sf_count_t MemoryTell(void* user) { return static_cast<MemoryFile*>(user)->position; }

SF_VIRTUAL_IO MemoryIo() {
  SF_VIRTUAL_IO io;
  io.get_filelen = MemoryLength;
  io.seek = MemorySeek;
  io.read = MemoryRead;
  io.write = MemoryWrite;
  io.tell = MemoryTell;
  return io;
}

struct SndfileCloser {
  void operator()(SNDFILE* file) const { sf_close(file); }
};
using SndfilePtr = std::unique_ptr<SNDFILE, SndfileCloser>;

absl::Status CheckFormat(const SF_INFO& info, absl::string_view name) {
  if (info.channels <= 0 || info.channels > kMaxChannels) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": unsupported channel count ", info.channels));
  }
  if (info.samplerate <= 0 || info.samplerate > 1000000) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": unsupported sample rate ", info.samplerate, " Hz"));
  }
  return absl::OkStatus();
}

// NaN/Inf check of `count` interleaved samples starting at frame `first`.
absl::Status CheckFinite(const float* samples, int64_t count, int channels, int64_t first, absl::string_view name) {
  for (int64_t i = 0; i < count; ++i) {
    if (!std::isfinite(samples[i])) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": sample ", first + i / channels, " of channel ",
                                                     i % channels, " is ", samples[i]));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<AudioBuffer> ReadOpened(SNDFILE* file, const SF_INFO& info, absl::string_view name) {
  if (absl::Status format = CheckFormat(info, name); !format.ok()) return format;
  AudioBuffer audio;
  audio.sample_rate_hz = info.samplerate;
  audio.num_channels = info.channels;
  std::vector<float> chunk(static_cast<size_t>(kReadChunkFrames) * info.channels);
  while (true) {
    const sf_count_t got = sf_readf_float(file, chunk.data(), kReadChunkFrames);
    if (got <= 0) break;
    if (static_cast<int64_t>(audio.samples.size()) + got * info.channels > kMaxSamples) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": longer than ", kMaxSamples, " samples"));
    }
    audio.samples.insert(audio.samples.end(), chunk.begin(), chunk.begin() + got * info.channels);
  }
  if (sf_error(file) != SF_ERR_NO_ERROR) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": decoding failed: ", sf_strerror(file)));
  }
  if (audio.samples.empty()) return absl::InvalidArgumentError(absl::StrCat(name, ": contains no audio samples"));
  if (absl::Status finite =
          CheckFinite(audio.samples.data(), static_cast<int64_t>(audio.samples.size()), info.channels, 0, name);
      !finite.ok()) {
    return finite;
  }
  return audio;
}

int SndfileFormat(AudioFileFormat format) {
  switch (format) {
    case AudioFileFormat::kWavPcm16:
      return SF_FORMAT_WAV | SF_FORMAT_PCM_16;
    case AudioFileFormat::kWavFloat32:
      return SF_FORMAT_WAV | SF_FORMAT_FLOAT;
    case AudioFileFormat::kFlac:
      return SF_FORMAT_FLAC | SF_FORMAT_PCM_16;
    case AudioFileFormat::kOggVorbis:
      return SF_FORMAT_OGG | SF_FORMAT_VORBIS;
  }
  return SF_FORMAT_WAV | SF_FORMAT_FLOAT;
}

}  // namespace

absl::StatusOr<AudioBuffer> ReadAudioBytes(absl::string_view bytes, absl::string_view name) {
  if (bytes.empty()) return absl::InvalidArgumentError(absl::StrCat(name, ": empty file"));
  MemoryFile memory;
  memory.data = bytes.data();
  memory.size = static_cast<sf_count_t>(bytes.size());
  SF_VIRTUAL_IO io = MemoryIo();
  SF_INFO info;
  std::memset(&info, 0, sizeof(info));
  SndfilePtr file(sf_open_virtual(&io, SFM_READ, &info, &memory));
  if (file == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": not a readable audio file: ", sf_strerror(nullptr)));
  }
  return ReadOpened(file.get(), info, name);
}

struct AudioBytesReader::State {
  MemoryFile memory;
  SndfilePtr file;
  std::string name;
  std::vector<float> interleaved;
};

AudioBytesReader::AudioBytesReader(std::unique_ptr<State> state) : state_(std::move(state)) {}
AudioBytesReader::~AudioBytesReader() = default;

absl::StatusOr<std::unique_ptr<AudioBytesReader>> AudioBytesReader::Open(absl::string_view bytes,
                                                                         absl::string_view name) {
  if (bytes.empty()) return absl::InvalidArgumentError(absl::StrCat(name, ": empty file"));
  auto state = std::make_unique<State>();
  state->name = std::string(name);
  state->memory.data = bytes.data();
  state->memory.size = static_cast<sf_count_t>(bytes.size());
  SF_VIRTUAL_IO io = MemoryIo();
  SF_INFO info;
  std::memset(&info, 0, sizeof(info));
  state->file.reset(sf_open_virtual(&io, SFM_READ, &info, &state->memory));
  if (state->file == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": not a readable audio file: ", sf_strerror(nullptr)));
  }
  if (absl::Status format = CheckFormat(info, name); !format.ok()) return format;
  if (info.frames <= 0) return absl::InvalidArgumentError(absl::StrCat(name, ": contains no audio samples"));
  std::unique_ptr<AudioBytesReader> reader(new AudioBytesReader(std::move(state)));
  reader->sample_rate_hz_ = info.samplerate;
  reader->num_channels_ = info.channels;
  // libsndfile reports an unknown length (FLAC STREAMINFO count 0) as SF_COUNT_MAX.
  reader->num_frames_ = info.frames == SF_COUNT_MAX ? -1 : info.frames;
  return reader;
}

absl::Status AudioBytesReader::ReadMono(int64_t max_frames, std::vector<float>* mono) {
  mono->clear();
  state_->interleaved.resize(static_cast<size_t>(max_frames) * num_channels_);
  const sf_count_t got = sf_readf_float(state_->file.get(), state_->interleaved.data(), max_frames);
  if (got < 0 || sf_error(state_->file.get()) != SF_ERR_NO_ERROR) {
    return absl::InvalidArgumentError(
        absl::StrCat(state_->name, ": decoding failed: ", sf_strerror(state_->file.get())));
  }
  if (absl::Status finite = CheckFinite(state_->interleaved.data(), got * num_channels_, num_channels_,
                                        frames_read_, state_->name);
      !finite.ok()) {
    return finite;
  }
  mono->resize(static_cast<size_t>(got));
  DownmixInterleaved(state_->interleaved.data(), got, num_channels_, mono->data());
  frames_read_ += got;
  return absl::OkStatus();
}

absl::StatusOr<AudioBuffer> ReadAudioFile(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::exists(path, error)) return absl::NotFoundError(absl::StrCat(path, ": no such file"));
  if (std::filesystem::is_directory(path, error)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": is a directory, expected an audio file"));
  }
  SF_INFO info;
  std::memset(&info, 0, sizeof(info));
  SndfilePtr file(sf_open(path.c_str(), SFM_READ, &info));
  if (file == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a readable audio file: ", sf_strerror(nullptr)));
  }
  return ReadOpened(file.get(), info, path);
}

void DownmixInterleaved(const float* interleaved, int64_t num_frames, int num_channels, float* mono) {
  if (num_channels == 1) {
    std::copy(interleaved, interleaved + num_frames, mono);
    return;
  }
  for (int64_t i = 0; i < num_frames; ++i) {
    float sum = 0.0f;
    for (int c = 0; c < num_channels; ++c) sum += interleaved[i * num_channels + c];
    mono[i] = sum / static_cast<float>(num_channels);
  }
}

std::vector<float> Downmix(const AudioBuffer& audio) {
  std::vector<float> mono(static_cast<size_t>(audio.num_frames()));
  if (!mono.empty()) DownmixInterleaved(audio.samples.data(), audio.num_frames(), audio.num_channels, mono.data());
  return mono;
}

absl::StatusOr<std::vector<float>> LoadMono16k(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(AudioBuffer audio, ReadAudioFile(path));
  absl::StatusOr<std::vector<float>> mono = Resample(Downmix(audio), audio.sample_rate_hz, 16000);
  if (!mono.ok()) return Annotate(mono.status(), path);
  return mono;
}

absl::StatusOr<std::vector<float>> LoadMono16kBytes(absl::string_view bytes, absl::string_view name) {
  PERSONA_ASSIGN_OR_RETURN(AudioBuffer audio, ReadAudioBytes(bytes, name));
  absl::StatusOr<std::vector<float>> mono = Resample(Downmix(audio), audio.sample_rate_hz, 16000);
  if (!mono.ok()) return Annotate(mono.status(), name);
  return mono;
}

absl::StatusOr<std::string> EncodeAudio(const AudioBuffer& audio, AudioFileFormat format) {
  if (audio.num_channels <= 0 || audio.num_channels > kMaxChannels || audio.sample_rate_hz <= 0 ||
      audio.samples.empty() || audio.samples.size() % audio.num_channels != 0) {
    return absl::InvalidArgumentError(absl::StrCat("audio: cannot encode ", audio.samples.size(), " samples in ",
                                                   audio.num_channels, " channels at ", audio.sample_rate_hz,
                                                   " Hz"));
  }
  std::string bytes;
  MemoryFile memory;
  memory.sink = &bytes;
  SF_VIRTUAL_IO io = MemoryIo();
  SF_INFO info;
  std::memset(&info, 0, sizeof(info));
  info.samplerate = audio.sample_rate_hz;
  info.channels = audio.num_channels;
  info.format = SndfileFormat(format);
  SndfilePtr file(sf_open_virtual(&io, SFM_WRITE, &info, &memory));
  if (file == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("audio: cannot encode: ", sf_strerror(nullptr)));
  }
  sf_command(file.get(), SFC_SET_CLIPPING, nullptr, SF_TRUE);
  const sf_count_t frames = static_cast<sf_count_t>(audio.num_frames());
  if (sf_writef_float(file.get(), audio.samples.data(), frames) != frames) {
    return absl::InternalError(absl::StrCat("audio: encoding failed: ", sf_strerror(file.get())));
  }
  file.reset();  // sf_close flushes headers and trailing blocks into `bytes`.
  return bytes;
}

absl::Status WriteAudioFile(const std::string& path, const AudioBuffer& audio, AudioFileFormat format) {
  absl::StatusOr<std::string> bytes = EncodeAudio(audio, format);
  if (!bytes.ok()) return Annotate(bytes.status(), path);
  return WriteStringToFile(path, *bytes);
}

}  // namespace persona::audio
