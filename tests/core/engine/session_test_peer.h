// Test access to a Session's buffers (Session befriends this class), so the
// production header carries no test-only accessors. Thread-safe like the
// Session: each call takes the session's lock.
#ifndef PERSONA_TESTS_CORE_ENGINE_SESSION_TEST_PEER_H_
#define PERSONA_TESTS_CORE_ENGINE_SESSION_TEST_PEER_H_

#include <cstddef>

#include "absl/synchronization/mutex.h"
#include "core/audio/features.h"
#include "core/engine/session.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {

class SessionTestPeer {
 public:
  // Bytes the session holds for audio features, windows, frames and words.
  static size_t RetainedBytes(const Session& session) {
    absl::MutexLock lock(&session.mu_);
    return session.features_.frame_features().capacity() * sizeof(float) +
           session.features_.mel_frames().capacity() * sizeof(float) +
           session.overlap_add_.retained_frames() * motion::kFrameFeatureDims * sizeof(double) +
           session.rms_.size() * sizeof(float) + session.arrivals_.size() * sizeof(session.arrivals_.front()) +
           session.words_.capacity() * sizeof(WordTiming);
  }
  // Seconds of audio the session has received.
  static double ReceivedAudioSeconds(const Session& session) {
    absl::MutexLock lock(&session.mu_);
    return static_cast<double>(session.features_.total_samples()) / audio::kSampleRateHz;
  }
};

}  // namespace persona::engine

#endif  // PERSONA_TESTS_CORE_ENGINE_SESSION_TEST_PEER_H_
