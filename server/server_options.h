// Everything persona-server can be configured with. main() fills it from
// flags (server_flags.cc, documented in docs/operations.md); tests fill it
// directly. Plain value type.
#ifndef PERSONA_SERVER_SERVER_OPTIONS_H_
#define PERSONA_SERVER_SERVER_OPTIONS_H_

#include <cstdint>
#include <string>

namespace persona::server {

struct ServerOptions {
  // Network. Port 0 picks a free port; the bound ports are logged first.
  std::string listen_address = "0.0.0.0";
  int port = 50051;
  int metrics_port = 9464;  // -1 disables the /metrics endpoint.

  // TLS: cert and key enable TLS; client_ca additionally requires and
  // verifies client certificates (mutual TLS).
  std::string tls_cert_path;
  std::string tls_key_path;
  std::string tls_client_ca_path;

  // Model. Empty model_dir loads the default model embedded in the binary.
  std::string model_dir;
  std::string device = "cpu";      // "cpu" or "cuda:N".
  std::string precision = "fp32";  // "fp32" or "bf16".
  int torch_threads = 0;           // 0 = one per hardware thread.
  int blas_threads = 1;            // OpenBLAS pool; see docs/performance.md.

  // Engine.
  int max_sessions = 64;
  int max_batch_size = 16;
  double max_queue_delay_ms = 5;
  // Live windows go first; a batch (Generate) window waits at most this long.
  double max_batch_wait_seconds = 10;
  // Live streams are admitted by measured capacity up to this busy share.
  double max_live_busy_share = 0.65;
  int max_queued_windows = 256;
  double max_buffered_audio_seconds = 30;

  // Per-stream limits.
  int64_t max_chunk_bytes = 1 << 20;        // One AudioChunk / file chunk.
  double idle_timeout_seconds = 30;         // No message before end of audio.
  double stalled_reader_timeout_seconds = 60;  // One response unaccepted this long.
  double max_stream_audio_seconds = 4 * 3600.0;
  int64_t max_upload_bytes = 256 << 20;     // One Generate file.
  int64_t max_total_upload_bytes = int64_t{1} << 30;  // All Generate uploads buffered at once.
  int max_style_frames = 30 * 120;          // Reference clip length.
  int max_queued_style_imports = 16;        // Configs with a style reference waiting for the import thread.
  int max_pending_responses = 64;           // Unsent messages before reads pause.

  // Resuming streams after a dropped connection: tokens last this long (0:
  // none are issued); replicas that resume each other's streams share the
  // key in this file (empty: a random key, tokens resume on this process).
  double resume_window_seconds = 30;
  std::string resume_key_file;

  // Drain on SIGTERM: in-flight streams get this long to finish.
  double drain_deadline_seconds = 30.0;
  // After the drain, /metrics answers this long more (the final counters).
  double metrics_linger_seconds = 0.0;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_SERVER_OPTIONS_H_
