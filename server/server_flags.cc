#include "server/server_flags.h"

#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"

ABSL_FLAG(std::string, listen_address, "0.0.0.0", "Address to bind gRPC and metrics on");
ABSL_FLAG(int, port, 50051, "gRPC port; 0 picks a free one");
ABSL_FLAG(int, metrics_port, 9464, "Prometheus /metrics port; 0 picks a free one, -1 disables");
ABSL_FLAG(std::string, tls_cert, "", "PEM server certificate chain (enables TLS with --tls_key)");
ABSL_FLAG(std::string, tls_key, "", "PEM server private key");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA bundle; when set, clients must present a certificate it signed");
ABSL_FLAG(std::string, model, "", "Model directory; empty = the default model embedded in the binary");
ABSL_FLAG(std::string, device, "cpu", "Inference device: cpu or cuda:N");
ABSL_FLAG(std::string, precision, "fp32", "Model precision: fp32, bf16 or int8");
ABSL_FLAG(int, threads, 0, "libtorch intra-op threads; 0 = one per hardware thread");
ABSL_FLAG(double, drain_deadline_seconds, 30.0,
          "On SIGTERM, how long in-flight streams may take to finish");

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
  options.drain_deadline_seconds = absl::GetFlag(FLAGS_drain_deadline_seconds);

  if (options.port < 0 || options.port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat("--port out of range: ", options.port));
  }
  if (options.metrics_port < -1 || options.metrics_port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("--metrics_port out of range: ", options.metrics_port));
  }
  if (options.tls_cert_path.empty() != options.tls_key_path.empty()) {
    return absl::InvalidArgumentError("--tls_cert and --tls_key must be given together");
  }
  if (!options.tls_client_ca_path.empty() && options.tls_cert_path.empty()) {
    return absl::InvalidArgumentError("--tls_client_ca needs --tls_cert and --tls_key");
  }
  if (options.drain_deadline_seconds < 0) {
    return absl::InvalidArgumentError("--drain_deadline_seconds must be >= 0");
  }
  return options;
}

}  // namespace persona::server
