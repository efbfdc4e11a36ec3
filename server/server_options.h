// Everything persona-server can be configured with. main() fills it from
// flags (server_flags.h); tests fill it directly. Plain value type.
#ifndef PERSONA_SERVER_SERVER_OPTIONS_H_
#define PERSONA_SERVER_SERVER_OPTIONS_H_

#include <string>

namespace persona::server {

struct ServerOptions {
  // Network. Port 0 picks a free port; the bound ports are logged first.
  std::string listen_address = "0.0.0.0";
  int port = 50051;
  int metrics_port = 9464;  // -1 disables the /metrics endpoint.

  // TLS: both set enables TLS; client_ca_path additionally requires and
  // verifies client certificates (mutual TLS).
  std::string tls_cert_path;
  std::string tls_key_path;
  std::string tls_client_ca_path;

  // Model. Empty model_dir loads the default model embedded in the binary.
  std::string model_dir;
  std::string device = "cpu";      // "cpu" or "cuda:N".
  std::string precision = "fp32";  // "fp32", "bf16" or "int8".
  int torch_threads = 0;           // 0 = one per hardware thread.

  // Drain on SIGTERM: in-flight streams get this long to finish.
  double drain_deadline_seconds = 30.0;
};

}  // namespace persona::server

#endif  // PERSONA_SERVER_SERVER_OPTIONS_H_
