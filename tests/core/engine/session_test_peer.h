// Test access to a Session's buffers (Session befriends this class), so the
// production header carries no test-only accessors. Thread-safe like the
// Session: each call takes the session's lock.
#ifndef PERSONA_TESTS_CORE_ENGINE_SESSION_TEST_PEER_H_
#define PERSONA_TESTS_CORE_ENGINE_SESSION_TEST_PEER_H_

#include <cstddef>

#include "absl/synchronization/mutex.h"
#include "core/engine/session.h"

namespace persona::engine {

class SessionTestPeer {
 public:
  // Bytes the session holds for audio features, windows, frames and words.
  static size_t RetainedBytes(const Session& session) {
    absl::MutexLock lock(&session.mu_);
    return session.timeline_.RetainedBytes() + session.finaliser_.RetainedBytes() +
           session.transcript_.RetainedBytes();
  }
  // Seconds of audio the session has received.
  static double ReceivedAudioSeconds(const Session& session) {
    absl::MutexLock lock(&session.mu_);
    return session.timeline_.received_seconds();
  }
};

}  // namespace persona::engine

#endif  // PERSONA_TESTS_CORE_ENGINE_SESSION_TEST_PEER_H_
