// A listening TCP socket for the project's small HTTP responders (the
// server's /metrics, the client's live preview): non-blocking, close-on-exec,
// on an IPv4 or IPv6 literal ("::" is dual-stack, "127.0.0.1" loopback
// only); and their responses. Pure functions; thread-safe.
#ifndef PERSONA_CORE_UTIL_TCP_LISTENER_H_
#define PERSONA_CORE_UTIL_TCP_LISTENER_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace persona {

struct TcpListener {
  int fd = -1;    // The caller owns it (close()).
  int port = 0;   // The bound port (what port 0 picked).
};

// Binds and listens. INVALID_ARGUMENT for an address that is not an IP
// literal, UNAVAILABLE when the port cannot be bound; messages start with
// `what` ("metrics", "preview").
absl::StatusOr<TcpListener> ListenTcp(const std::string& address, int port, absl::string_view what);

// "address:port", an IPv6 literal in brackets ("[::]:50051"), as gRPC and
// URLs write it.
std::string HostPort(const std::string& address, int port);

// A whole HTTP/1.1 response that closes the connection.
std::string HttpResponse(int code, absl::string_view reason, absl::string_view content_type, absl::string_view body);

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_TCP_LISTENER_H_
