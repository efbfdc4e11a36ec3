#include "server/server_flags.h"

#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "core/model/gesture_model.h"

ABSL_FLAG(std::string, listen_address, "0.0.0.0", "Address to bind gRPC and metrics on");
ABSL_FLAG(int, port, 50051, "gRPC port; 0 picks a free one");
ABSL_FLAG(int, metrics_port, 9464, "Prometheus /metrics port; 0 picks a free one, -1 disables");
ABSL_FLAG(std::string, tls_cert, "", "PEM server certificate chain (enables TLS with --tls_key)");
ABSL_FLAG(std::string, tls_key, "", "PEM server private key");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA bundle; when set, clients must present a certificate it signed");
ABSL_FLAG(std::string, model, "", "Model directory; empty = the default model embedded in the binary");
ABSL_FLAG(std::string, device, "cpu", "Inference device: cpu or cuda:N");
ABSL_FLAG(std::string, precision, "fp32", "Model precision: fp32 or bf16");
ABSL_FLAG(int, threads, 0, "libtorch intra-op threads; 0 = one per hardware thread");
ABSL_FLAG(int, blas_threads, 1, "OpenBLAS threads (0 = one per hardware thread)");
ABSL_FLAG(int, max_sessions, 64, "Concurrent sessions (streams and batch jobs); more get RESOURCE_EXHAUSTED");
ABSL_FLAG(int, max_batch_size, 16, "Windows per model call");
ABSL_FLAG(double, max_queue_delay_ms, 5, "How long a ready window may wait for a fuller batch");
ABSL_FLAG(double, max_live_busy_share, 0.65,
          "Admit a live stream only while the open live streams, one more included, need at most this share of "
          "the device's throughput (each priced at its profile's window cost measured at start; 0: off, "
          "--max_sessions alone)");
ABSL_FLAG(double, max_batch_wait_seconds, 10,
          "A Generate job's window waits behind live streams' windows at most this long, then takes its turn");
ABSL_FLAG(int, max_queued_windows, 256, "Inference queue bound; beyond it sessions get RESOURCE_EXHAUSTED");
ABSL_FLAG(double, max_buffered_audio_seconds, 30, "Audio a session buffers before reads pause");
ABSL_FLAG(int64_t, max_chunk_bytes, 1 << 20, "Largest audio or file chunk per message");
ABSL_FLAG(double, idle_timeout_seconds, 30, "A stream with no message for this long (before end of audio) "
                                            "ends with DEADLINE_EXCEEDED");
ABSL_FLAG(double, stalled_reader_timeout_seconds, 60,
          "A stream whose client accepts no response for this long is cancelled (DEADLINE_EXCEEDED)");
ABSL_FLAG(double, max_stream_audio_seconds, 4 * 3600.0, "Most audio per stream; more is OUT_OF_RANGE");
ABSL_FLAG(int64_t, max_upload_bytes, int64_t{256} << 20, "Largest audio file a Generate call may upload");
ABSL_FLAG(int64_t, max_total_upload_bytes, int64_t{1} << 30,
          "Bytes all Generate uploads may buffer at once; beyond it uploads get RESOURCE_EXHAUSTED");
ABSL_FLAG(int, max_style_frames, 30 * 120, "Longest style reference clip in frames (at most 3600: two minutes)");
ABSL_FLAG(int, max_queued_style_imports, 16,
          "Session configs with a style reference waiting to be parsed (one thread parses them); beyond it "
          "RESOURCE_EXHAUSTED");
ABSL_FLAG(double, resume_window_seconds, 30,
          "How long a stream's resume token lets it continue after its connection drops (0: no tokens)");
ABSL_FLAG(std::string, resume_key_file, "",
          "File holding the resume-token signing key (at least 32 bytes), shared by replicas that resume each "
          "other's streams; empty: a random key, tokens resume only on this process");
ABSL_FLAG(double, drain_deadline_seconds, 30.0,
          "On SIGTERM, how long in-flight streams may take to finish");
ABSL_FLAG(double, metrics_linger_seconds, 0.0,
          "After the drain, how long /metrics keeps answering before the process exits (one scrape interval "
          "lets Prometheus see the final counters)");

namespace persona::server {

absl::StatusOr<ServerOptions> ServerOptionsFromFlags() {
  ServerOptions options;
  options.listen_address = absl::GetFlag(FLAGS_listen_address);
  options.port = absl::GetFlag(FLAGS_port);
  options.metrics_port = absl::GetFlag(FLAGS_metrics_port);
  options.tls_cert_path = absl::GetFlag(FLAGS_tls_cert);
  options.tls_key_path = absl::GetFlag(FLAGS_tls_key);
  options.tls_client_ca_path = absl::GetFlag(FLAGS_tls_client_ca);
  options.model_dir = absl::GetFlag(FLAGS_model);
  options.device = absl::GetFlag(FLAGS_device);
  options.precision = absl::GetFlag(FLAGS_precision);
  options.torch_threads = absl::GetFlag(FLAGS_threads);
  options.blas_threads = absl::GetFlag(FLAGS_blas_threads);
  options.max_sessions = absl::GetFlag(FLAGS_max_sessions);
  options.max_batch_size = absl::GetFlag(FLAGS_max_batch_size);
  options.max_queue_delay_ms = absl::GetFlag(FLAGS_max_queue_delay_ms);
  options.max_batch_wait_seconds = absl::GetFlag(FLAGS_max_batch_wait_seconds);
  options.max_live_busy_share = absl::GetFlag(FLAGS_max_live_busy_share);
  options.max_queued_windows = absl::GetFlag(FLAGS_max_queued_windows);
  options.max_buffered_audio_seconds = absl::GetFlag(FLAGS_max_buffered_audio_seconds);
  options.max_chunk_bytes = absl::GetFlag(FLAGS_max_chunk_bytes);
  options.idle_timeout_seconds = absl::GetFlag(FLAGS_idle_timeout_seconds);
  options.stalled_reader_timeout_seconds = absl::GetFlag(FLAGS_stalled_reader_timeout_seconds);
  options.max_stream_audio_seconds = absl::GetFlag(FLAGS_max_stream_audio_seconds);
  options.max_upload_bytes = absl::GetFlag(FLAGS_max_upload_bytes);
  options.max_total_upload_bytes = absl::GetFlag(FLAGS_max_total_upload_bytes);
  options.max_style_frames = absl::GetFlag(FLAGS_max_style_frames);
  options.max_queued_style_imports = absl::GetFlag(FLAGS_max_queued_style_imports);
  options.resume_window_seconds = absl::GetFlag(FLAGS_resume_window_seconds);
  options.resume_key_file = absl::GetFlag(FLAGS_resume_key_file);
  options.drain_deadline_seconds = absl::GetFlag(FLAGS_drain_deadline_seconds);
  options.metrics_linger_seconds = absl::GetFlag(FLAGS_metrics_linger_seconds);
  return ValidateServerOptions(options);
}

absl::StatusOr<ServerOptions> ValidateServerOptions(const ServerOptions& options) {
  auto fail = [](absl::string_view flag, absl::string_view why) {
    return absl::InvalidArgumentError(absl::StrCat("--", flag, " ", why));
  };
  if (options.port < 0 || options.port > 65535) return fail("port", "out of range");
  if (options.metrics_port < -1 || options.metrics_port > 65535) return fail("metrics_port", "out of range");
  if (options.tls_cert_path.empty() != options.tls_key_path.empty()) {
    return fail("tls_cert", "and --tls_key must be given together");
  }
  if (!options.tls_client_ca_path.empty() && options.tls_cert_path.empty()) {
    return fail("tls_client_ca", "needs --tls_cert and --tls_key");
  }
  if (options.max_sessions < 1) return fail("max_sessions", "must be >= 1");
  if (options.max_batch_size < 1) return fail("max_batch_size", "must be >= 1");
  if (options.max_queue_delay_ms < 0) return fail("max_queue_delay_ms", "must be >= 0");
  if (!(options.max_batch_wait_seconds >= 0)) return fail("max_batch_wait_seconds", "must be >= 0");
  if (!(options.max_live_busy_share >= 0 && options.max_live_busy_share <= 1)) {
    return fail("max_live_busy_share", "must be in [0, 1]");
  }
  if (options.max_queued_windows < options.max_sessions) {
    // A session has at most one job (its style, or its next window) waiting:
    // a smaller bound would fail running streams instead of refusing new ones.
    return fail("max_queued_windows", absl::StrCat("(", options.max_queued_windows, ") must be at least --max_sessions (",
                                                   options.max_sessions, "): each session has one window waiting"));
  }
  // Above two windows of audio (2 x 4.27 s), so a paused session always has
  // a window it can run.
  if (options.max_buffered_audio_seconds < 10) return fail("max_buffered_audio_seconds", "must be >= 10");
  // gRPC's receive limit (an int) is twice the chunk bound.
  if (options.max_chunk_bytes < 1024 || options.max_chunk_bytes > (int64_t{256} << 20)) {
    return fail("max_chunk_bytes", "must be in [1024, 268435456] (256 MiB)");
  }
  if (options.idle_timeout_seconds <= 0) return fail("idle_timeout_seconds", "must be > 0");
  if (options.stalled_reader_timeout_seconds <= 0) return fail("stalled_reader_timeout_seconds", "must be > 0");
  if (options.max_stream_audio_seconds <= 0) return fail("max_stream_audio_seconds", "must be > 0");
  if (options.max_upload_bytes < 1024) return fail("max_upload_bytes", "must be >= 1024");
  if (options.max_total_upload_bytes < options.max_upload_bytes) {
    return fail("max_total_upload_bytes", "must be >= max_upload_bytes");
  }
  if (options.max_style_frames < 4 || options.max_style_frames > model::kMaxStyleReferenceFrames) {
    return fail("max_style_frames", absl::StrCat("must be in [4, ", model::kMaxStyleReferenceFrames,
                                                 "]: the model encodes at most two minutes"));
  }
  if (options.max_queued_style_imports < 1) return fail("max_queued_style_imports", "must be >= 1");
  if (!(options.resume_window_seconds >= 0 && options.resume_window_seconds <= 3600)) {
    return fail("resume_window_seconds", "must be in [0, 3600]");
  }
  if (!options.resume_key_file.empty() && options.resume_window_seconds == 0) {
    return fail("resume_key_file", "has no use with --resume_window_seconds=0");
  }
  if (options.drain_deadline_seconds < 0) return fail("drain_deadline_seconds", "must be >= 0");
  if (!(options.metrics_linger_seconds >= 0 && options.metrics_linger_seconds <= 600)) {
    return fail("metrics_linger_seconds", "must be in [0, 600]");
  }
  if (options.torch_threads < 0 || options.blas_threads < 0) return fail("threads", "must be >= 0");
  return options;
}

}  // namespace persona::server
