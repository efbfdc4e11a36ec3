// persona-client stream: a live session over StreamGestures.
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "absl/cleanup/cleanup.h"
#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "client/client_common.h"
#include "client/commands.h"
#include "client/motion_files.h"
#include "client/motion_output.h"
#include "client/preview_server.h"
#include "core/audio/audio_file.h"
#include "core/audio/resampler.h"
#include "core/motion/motion_clip.h"
#include "core/motion/skeleton.h"
#include "core/util/file_io.h"
#include "core/util/tcp_listener.h"
#include "nlohmann/json.hpp"
#include "proto/persona/v1/gesture_service.grpc.pb.h"

ABSL_FLAG(std::string, audio, "", "Audio file (wav, flac, ogg, ...) or, for generate, a folder of them");
ABSL_FLAG(std::string, out, "",
          "stream: the motion file, by extension .npz (BEAT2), .bvh or .glb (glTF binary); generate: an output "
          "folder, or with one audio file that file");
ABSL_FLAG(std::string, jsonl, "", "stream: also write every frame as a JSON line to this file");
ABSL_FLAG(bool, as_fast_as_possible, false, "stream: send audio as fast as the server takes it, not in real time");
ABSL_FLAG(int, chunk_ms, 100, "stream: audio per message, in milliseconds");
ABSL_FLAG(int, preview_port, -1,
          "stream: serve a live browser preview of this session on this port (0 picks one; -1, the default: off)");
ABSL_FLAG(std::string, preview_address, "127.0.0.1",
          "stream: the live preview's listen address (loopback by default; \"::\" for every interface)");
ABSL_FLAG(double, preview_linger_seconds, 0, "stream: keep the live preview up this long after the stream ends");
ABSL_FLAG(int, max_reconnects, 3,
          "stream: when the connection drops, resume the session this many times from its latest resume token "
          "(0: never)");
ABSL_FLAG(int64_t, drop_after_frames, 0,
          "stream: fault injection: cut the first connection once this many frames arrived, then resume (0: off)");

namespace persona::client {
namespace {

using persona::v1::StreamGesturesRequest;
using persona::v1::StreamGesturesResponse;

// The client's clock for each chunk sent: (last input sample + 1, time).
struct SendLog {
  absl::Mutex mu;
  std::vector<std::pair<int64_t, absl::Time>> chunks ABSL_GUARDED_BY(mu);

  absl::Time TimeOfSample(int64_t sample) {
    absl::MutexLock lock(&mu);
    for (const auto& [end, time] : chunks) {
      if (end >= sample) return time;
    }
    return chunks.empty() ? absl::Now() : chunks.back().second;
  }
};

// f32le on the wire: the server decodes the file's own samples, as Generate
// would, with no rounding to 16 bits and no clipping of float files.
std::string ToF32le(const float* samples, size_t count) {
  std::string bytes(count * 4, '\0');
  for (size_t i = 0; i < count; ++i) {
    uint32_t bits;
    std::memcpy(&bits, &samples[i], sizeof(bits));
    for (int b = 0; b < 4; ++b) bytes[4 * i + b] = static_cast<char>((bits >> (8 * b)) & 0xff);
  }
  return bytes;
}

// The largest audio message the client sends; below the server's default
// max_chunk_bytes (1 MiB).
constexpr int64_t kMaxChunkBytes = 512 << 10;
constexpr int kMaxServerChannels = 8;

// StreamSummary.style_speakers as [{"id", "name", "weight"}].
nlohmann::json StyleSpeakersJson(const persona::v1::StreamSummary& summary) {
  nlohmann::json speakers = nlohmann::json::array();
  for (const persona::v1::SpeakerWeight& speaker : summary.style_speakers()) {
    speakers.push_back({{"id", speaker.speaker_id()}, {"name", speaker.name()}, {"weight", speaker.weight()}});
  }
  return speakers;
}

// The newest frame's joint positions to the live preview's viewers.
void PublishLastFrame(const motion::MotionClip& clip, PreviewServer& preview) {
  const size_t last = static_cast<size_t>(clip.num_frames - 1);
  float positions[3 * motion::kNumJoints];
  motion::SmplxSkeleton::Default().ForwardKinematics(&clip.poses[last * motion::kPoseDims], &clip.trans[last * 3],
                                                     positions);
  preview.Publish(last, positions);
}

}  // namespace

int RunStream() {
  const std::string path = absl::GetFlag(FLAGS_audio), out_path = absl::GetFlag(FLAGS_out);
  if (path.empty() || out_path.empty()) {
    std::fprintf(stderr, "stream needs --audio=FILE and --out=FILE.npz|.bvh|.glb\n");
    return 2;
  }
  const absl::StatusOr<MotionFileFormat> out_format = MotionFileFormatOfPath(out_path);
  if (!out_format.ok()) {
    std::fprintf(stderr, "--out: %s\n", std::string(out_format.status().message()).c_str());
    return 2;
  }
  const int chunk_ms = absl::GetFlag(FLAGS_chunk_ms);
  if (chunk_ms < 10 || chunk_ms > 5000) {
    std::fprintf(stderr, "--chunk_ms must be in [10, 5000], got %d\n", chunk_ms);
    return 2;
  }
  // Found out now, not after streaming the whole file.
  if (absl::Status writable = CheckWritableFile(out_path); !writable.ok()) {
    std::fprintf(stderr, "--out: %s\n", writable.ToString().c_str());
    return EXIT_FAILURE;
  }
  auto audio_file = audio::ReadAudioFile(path);
  if (!audio_file.ok()) {
    std::fprintf(stderr, "%s\n", audio_file.status().ToString().c_str());
    return EXIT_FAILURE;
  }
  audio::AudioBuffer audio = *std::move(audio_file);
  if (audio.sample_rate_hz < 8000 || audio.sample_rate_hz > 48000) {
    // The server takes 8..48 kHz; resample anything else here.
    auto resampled = audio::Resample(audio::Downmix(audio), audio.sample_rate_hz, 16000);
    if (!resampled.ok()) {
      std::fprintf(stderr, "%s\n", resampled.status().ToString().c_str());
      return EXIT_FAILURE;
    }
    audio = audio::AudioBuffer{16000, 1, *std::move(resampled)};
  } else if (audio.num_channels > kMaxServerChannels) {
    audio = audio::AudioBuffer{audio.sample_rate_hz, 1, audio::Downmix(audio)};  // As the server would.
  }
  const int64_t total_frames = static_cast<int64_t>(audio.samples.size()) / audio.num_channels;
  const double duration = static_cast<double>(total_frames) / audio.sample_rate_hz;

  StreamGesturesRequest config_message;
  auto* config = config_message.mutable_config();
  config->mutable_audio()->set_sample_rate_hz(audio.sample_rate_hz);
  config->mutable_audio()->set_encoding(persona::v1::AUDIO_ENCODING_PCM_F32LE);
  config->mutable_audio()->set_num_channels(audio.num_channels);
  if (absl::Status status = FillGenerationOptions(config->mutable_options()); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.ToString().c_str());
    return 2;
  }
  std::unique_ptr<PreviewServer> preview;
  if (const int preview_port = absl::GetFlag(FLAGS_preview_port); preview_port >= 0) {
    auto started = PreviewServer::Start(absl::GetFlag(FLAGS_preview_address), preview_port,
                                        std::string(Basename(path)), 30.0);
    if (!started.ok()) {
      std::fprintf(stderr, "--preview_port: %s\n", started.status().ToString().c_str());
      return EXIT_FAILURE;
    }
    preview = *std::move(started);
    std::fprintf(stderr, "live preview at http://%s/ (this session only)\n",
                 HostPort(absl::GetFlag(FLAGS_preview_address), preview->port()).c_str());
  }
  MotionOutput output;
  if (absl::Status status = output.Open(absl::GetFlag(FLAGS_jsonl)); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.ToString().c_str());
    return EXIT_FAILURE;
  }
  auto channel = MakeChannelOrReport();
  if (channel == nullptr) return EXIT_FAILURE;
  auto stub = persona::v1::GestureService::NewStub(channel);

  const bool fast = absl::GetFlag(FLAGS_as_fast_as_possible);
  const int64_t chunk_frames =
      std::clamp<int64_t>(static_cast<int64_t>(audio.sample_rate_hz) * chunk_ms / 1000, 1,
                          kMaxChunkBytes / (4 * static_cast<int64_t>(audio.num_channels)));
  const int max_reconnects = std::max(0, absl::GetFlag(FLAGS_max_reconnects));
  const int64_t drop_after_frames = absl::GetFlag(FLAGS_drop_after_frames);
  SendLog sent;
  const absl::Time start = absl::Now();
  std::vector<double> lags;
  double first_frame_latency = -1;
  persona::v1::StreamSummary summary;
  std::string session_id;
  std::vector<std::string> style_parts;
  absl::Status data_status;
  persona::v1::ResumePoint resume_point;  // The latest received.
  int reconnects = 0;
  grpc::Status status;
  while (true) {
    // One connection: the whole audio, or after a drop the rest of it from
    // the resume point's sample (the client keeps its audio, as a meeting
    // client keeps its last seconds).
    const bool resuming = reconnects > 0;
    StreamGesturesRequest message = config_message;
    if (resuming) {
      message.mutable_config()->mutable_resume()->set_token(resume_point.token());
      message.mutable_config()->mutable_resume()->set_next_frame_index(static_cast<uint64_t>(output.frames()));
    }
    const int64_t first_sample = resuming ? static_cast<int64_t>(resume_point.audio_sample()) : 0;
    grpc::ClientContext context;
    // Generous, but always a deadline: the stream lasts about as long as its audio.
    context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(120 + 3 * duration)));
    auto stream = stub->StreamGestures(&context);
    std::thread writer([&] {
      if (!stream->Write(message)) return;
      StreamGesturesRequest chunk;
      for (int64_t first = first_sample; first < total_frames; first += chunk_frames) {
        const int64_t count = std::min(chunk_frames, total_frames - first);
        if (!fast) {
          // A live microphone delivers a chunk once its audio has happened
          // (audio sent again after a drop has: it goes at once).
          absl::SleepFor(start + absl::Seconds(static_cast<double>(first + count) / audio.sample_rate_hz) -
                         absl::Now());
        }
        *chunk.mutable_audio()->mutable_data() =
            ToF32le(audio.samples.data() + first * audio.num_channels, static_cast<size_t>(count * audio.num_channels));
        {
          absl::MutexLock lock(&sent.mu);
          // Audio sent again keeps its first sending time (TimeOfSample
          // finds the earliest chunk): its frames' lag includes the outage.
          sent.chunks.emplace_back(first + count, absl::Now());
        }
        if (!stream->Write(chunk)) return;
      }
      StreamGesturesRequest end;
      end.mutable_end_of_audio();
      stream->Write(end);
      stream->WritesDone();
    });

    StreamGesturesResponse response;
    bool dropped_on_purpose = false;
    while (stream->Read(&response)) {
      const absl::Time now = absl::Now();
      if (response.has_started()) {
        if (!resuming) output.Start(response.started());
        session_id = response.started().session_id();
        style_parts = StyledPartNames(response.started());
      } else if (response.has_frames()) {
        for (const auto& frame : response.frames().frames()) {
          if (data_status.ok()) data_status = output.Add(frame);
          if (preview != nullptr && data_status.ok()) PublishLastFrame(output.clip(), *preview);
          // The frame is complete once the audio up to its end was sent.
          const int64_t end_sample = static_cast<int64_t>(
              std::ceil(static_cast<double>(frame.index() + 1) * audio.sample_rate_hz / 30.0));
          lags.push_back(absl::ToDoubleSeconds(now - sent.TimeOfSample(std::min(end_sample, total_frames))));
          if (first_frame_latency < 0) first_frame_latency = absl::ToDoubleSeconds(now - sent.TimeOfSample(1));
        }
        if (!resuming && drop_after_frames > 0 && output.frames() >= drop_after_frames && !dropped_on_purpose &&
            !resume_point.token().empty()) {
          dropped_on_purpose = true;
          context.TryCancel();
        }
      } else if (response.has_resume()) {
        resume_point = response.resume();
      } else if (response.has_summary()) {
        summary = response.summary();
      }
    }
    writer.join();
    status = stream->Finish();
    // A lost connection (or the injected cut) resumes the same session if
    // the server gave a resume point; an error the server chose does not.
    // A resume a full replica refused may find room on the next try.
    const bool lost = status.error_code() == grpc::StatusCode::UNAVAILABLE ||
                      (dropped_on_purpose && status.error_code() == grpc::StatusCode::CANCELLED) ||
                      (resuming && status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED);
    if (status.ok() || !lost || !data_status.ok() || resume_point.token().empty() || reconnects >= max_reconnects) {
      break;
    }
    ++reconnects;
    std::fprintf(stderr, "connection lost (%s); resuming at frame %lld from audio sample %llu (attempt %d of %d)\n",
                 status.error_message().c_str(), static_cast<long long>(output.frames()),
                 static_cast<unsigned long long>(resume_point.audio_sample()), reconnects, max_reconnects);
    absl::SleepFor(absl::Milliseconds(100) * (1 << std::min(reconnects - 1, 4)));
  }
  if (preview != nullptr) preview->Finish();
  // The preview lingers only once the result is on disk: this runs at return.
  absl::Cleanup linger = [&preview] {
    if (preview != nullptr) absl::SleepFor(absl::Seconds(absl::GetFlag(FLAGS_preview_linger_seconds)));
  };
  const double wall = absl::ToDoubleSeconds(absl::Now() - start);
  if (!status.ok()) {
    std::fprintf(stderr, "stream failed: %s: %s\n", absl::StatusCodeToString(static_cast<absl::StatusCode>(
                                                         status.error_code())).c_str(),
                 status.error_message().c_str());
    // Frames already received are not thrown away, but kept apart from a
    // complete result.
    if (output.frames() > 0 && data_status.ok()) {
      const std::string partial = absl::StrCat(out_path, ".partial", MotionFileExtension(*out_format));
      if (WriteMotionFile(partial, output.clip(), *out_format).ok()) {
        std::fprintf(stderr, "the %lld frames received are in %s\n", static_cast<long long>(output.frames()),
                     partial.c_str());
      }
    }
    return EXIT_FAILURE;
  }
  if (!data_status.ok()) {
    std::fprintf(stderr, "bad data from the server: %s\n", data_status.ToString().c_str());
    return EXIT_FAILURE;
  }
  if (absl::Status written = WriteMotionFile(out_path, output.clip(), *out_format); !written.ok()) {
    std::fprintf(stderr, "%s\n", written.ToString().c_str());
    return EXIT_FAILURE;
  }
  const double rtf = summary.audio_seconds() > 0 ? summary.compute_seconds() / summary.audio_seconds() : 0;
  std::fprintf(stderr,
               "session %s: %lld frames for %.2f s of audio -> %s%s\n"
               "first-frame latency %.3f s, lag p50 %.3f s p95 %.3f s p99 %.3f s, real-time factor %.3f, wall %.2f s\n"
               "style from the reference: %s%s\n",
               session_id.c_str(), static_cast<long long>(output.frames()), duration, out_path.c_str(),
               reconnects > 0 ? absl::StrCat(" (resumed after ", reconnects, " dropped connection(s))").c_str() : "",
               first_frame_latency, Percentile(lags, 50), Percentile(lags, 95), Percentile(lags, 99), rtf, wall,
               style_parts.empty() ? "none (the speaker's own style)" : absl::StrJoin(style_parts, ", ").c_str(),
               summary.style_speakers().empty() ? ""
                                                : absl::StrCat("; it resembles ", ResembledSpeakersText(summary)).c_str());
  if (JsonOutput()) {
    nlohmann::json json = {{"command", "stream"},
                           {"session_id", session_id},
                           {"frames", output.frames()},
                           {"audio_seconds", duration},
                           {"first_frame_latency_seconds", first_frame_latency},
                           {"lag_p50_seconds", Percentile(lags, 50)},
                           {"lag_p95_seconds", Percentile(lags, 95)},
                           {"lag_p99_seconds", Percentile(lags, 99)},
                           {"realtime_factor", rtf},
                           {"server_compute_seconds", summary.compute_seconds()},
                           {"wall_seconds", wall},
                           {"reconnects", reconnects},
                           {"style_parts", style_parts},
                           {"style_speakers", StyleSpeakersJson(summary)},
                           {"out", out_path}};
    std::printf("%s\n", json.dump().c_str());
  }
  return EXIT_SUCCESS;
}

}  // namespace persona::client
