// What a client asks of one stream (SessionOptions), the bounds the engine
// holds it to (SessionLimits), and the validation rules for what a client
// sends: each rule lives here once and the RPC edge calls the same function.
// Plain values; thread-compatible.
#ifndef PERSONA_CORE_ENGINE_SESSION_OPTIONS_H_
#define PERSONA_CORE_ENGINE_SESSION_OPTIONS_H_

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"

#include "core/audio/pcm_decoder.h"
#include "core/engine/engine_observer.h"
#include "core/engine/profile.h"
#include "core/engine/session_checkpoint.h"
#include "core/model/gesture_model.h"

namespace persona::engine {

inline constexpr int kMinSampleRateHz = 8000;
inline constexpr int kMaxSampleRateHz = 48000;
inline constexpr int kMaxAudioChannels = 8;

struct AudioFormat {
  int sample_rate_hz = 16000;  // kMinSampleRateHz..kMaxSampleRateHz
  audio::PcmEncoding encoding = audio::PcmEncoding::kS16le;
  int num_channels = 1;  // 1..kMaxAudioChannels
};

// INVALID_ARGUMENT naming `audio.sample_rate_hz` or `audio.num_channels`
// when either is outside its range. Takes wide integers so the RPC edge
// can check its unsigned fields before any narrowing.
absl::Status ValidateAudioFormat(int64_t sample_rate_hz, int64_t num_channels);

// A transcript word with its time in the session's audio.
struct WordTiming {
  std::string word;
  double start_seconds = 0;
  double end_seconds = 0;
};

// INVALID_ARGUMENT ("word 'x' has bad times [a, b]") unless
// 0 <= start <= end < infinity.
absl::Status ValidateWordTiming(const WordTiming& word);

struct SessionOptions {
  AudioFormat audio;
  int speaker_index = 0;
  // Clips whose style the styled parts follow (see GestureModel::EncodeStyles);
  // empty: the speaker's own style. Encoded once, on the worker.
  std::vector<model::StyleReference> style_references;
  StreamProfile profile;
  uint64_t seed = 0;
  // kBatch for Generate jobs: their windows wait while live ones are queued.
  TrafficClass traffic = TrafficClass::kLive;
  // Deliver a SessionCheckpoint after each window's frames
  // (FrameSink::OnCheckpoint), for streams that may resume.
  bool checkpoints = false;
  // Continue a stream from this checkpoint instead of starting one: `seed`
  // is the checkpoint's, and the audio pushed starts at the client's sample
  // ReplayInputSample(*resume, audio.sample_rate_hz).
  std::optional<SessionCheckpoint> resume;
};

struct SessionLimits {
  // Audio received but not yet consumed by a window. Beyond it PushAudio asks
  // the caller to pause until FrameSink::OnAudioCapacity.
  double max_buffered_audio_seconds = 30.0;
  // Total audio per stream; more is OUT_OF_RANGE.
  double max_stream_audio_seconds = 4 * 3600.0;
  // Pending transcript words.
  size_t max_pending_words = 4096;
};

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_SESSION_OPTIONS_H_
