// PreviewServer: the live browser preview of one streaming session, served
// by the persona-client process that owns the session (so it can only ever
// show that session: the server exposes nothing). Off unless
// `persona-client stream --preview_port=N`; binds 127.0.0.1 unless told
// otherwise.
//
//   GET /            the preview page (web/src), taking its frames live
//   GET /preview.js  the page's script (three.js bundled)
//   GET /motion.js   the skeleton's description and the WebSocket's path
//   GET /frames      WebSocket (RFC 6455): one binary message per frame,
//                    its index (uint32 LE) then 55 x 3 float32 LE joint
//                    positions in metres, from the frame at which the
//                    viewer joined
//
// Only the page it serves may watch: a WebSocket whose Origin is another
// site's, or whose Host is a DNS name (DNS rebinding) rather than an IP
// literal or localhost, gets 403.
//
// Bounded: at most `max_viewers` WebSockets and `max_connections` sockets
// in all (the oldest plain request is dropped for a newcomer); a viewer that
// falls `max_backlog_bytes` behind is disconnected rather than buffered;
// requests are at most 8 KiB and must complete within 5 s. One thread polls
// every socket. Publish and Finish may be called from any thread; Start and
// the destructor from one.
#ifndef PERSONA_CLIENT_PREVIEW_SERVER_H_
#define PERSONA_CLIENT_PREVIEW_SERVER_H_

#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace persona::client {

struct PreviewServerOptions {
  int max_viewers = 4;
  int max_connections = 16;
  size_t max_backlog_bytes = 4 << 20;  // About 3 minutes of frames.
};

class PreviewServer {
 public:
  // Binds `address:port` (an IP literal; port 0 picks one) and serves.
  static absl::StatusOr<std::unique_ptr<PreviewServer>> Start(const std::string& address, int port,
                                                              const std::string& title, double frame_rate_hz,
                                                              const PreviewServerOptions& options = {});
  PreviewServer(const PreviewServer&) = delete;
  PreviewServer& operator=(const PreviewServer&) = delete;
  ~PreviewServer();  // Closes every connection and stops.

  int port() const { return port_; }

  // Sends frame `index` (joint positions, 55 x 3 metres) to every viewer.
  void Publish(uint64_t index, const float* joint_positions);
  // No more frames: viewers get a WebSocket close once they have them all.
  void Finish();
  // Viewers connected now.
  int viewers() const;

 private:
  struct Connection;

  PreviewServer(int listen_fd, int port, const std::string& title, double frame_rate_hz,
                const PreviewServerOptions& options);
  void Serve();
  void Wake();
  bool OnReadable(Connection& connection);
  bool OnWritable(Connection& connection);
  // The reply to a complete request; may turn `connection` into a viewer.
  std::string Respond(const std::string& request, Connection& connection);

  const int listen_fd_;
  const int port_;
  const std::string page_;
  const std::string motion_script_;
  const PreviewServerOptions options_;
  int wake_pipe_[2] = {-1, -1};
  std::thread thread_;

  mutable absl::Mutex mu_;
  std::vector<std::string> published_ ABSL_GUARDED_BY(mu_);  // WebSocket messages not yet handed out.
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  int viewers_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace persona::client

#endif  // PERSONA_CLIENT_PREVIEW_SERVER_H_
