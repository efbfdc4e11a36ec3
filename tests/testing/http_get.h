// A minimal blocking HTTP/1.1 client over a raw socket, IPv4 or IPv6, for
// tests of the metrics endpoint: no library hides what goes on the wire.
#ifndef PERSONA_TESTS_TESTING_HTTP_GET_H_
#define PERSONA_TESTS_TESTING_HTTP_GET_H_

#include <string>

#include "absl/status/statusor.h"

namespace persona::testing {

// A connected TCP socket to `address` (an IPv4 or IPv6 literal) and `port`,
// with 10 s send and receive timeouts. The caller closes it.
absl::StatusOr<int> ConnectTcp(const std::string& address, int port);

// Sends `bytes` on `fd` (all of them, or an error).
absl::Status SendBytes(int fd, const std::string& bytes);

// Reads until the peer closes (or the receive timeout): the whole response.
std::string ReadToClose(int fd);

// GET `path` from address:port: the whole response, status line first.
absl::StatusOr<std::string> HttpGet(const std::string& address, int port, const std::string& path);

}  // namespace persona::testing

#endif  // PERSONA_TESTS_TESTING_HTTP_GET_H_
