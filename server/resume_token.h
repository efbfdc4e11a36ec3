// ResumeTokens: turns a session's engine::SessionCheckpoint into the opaque
// resume token a client gets with each ResumePoint, and checks one a client
// brings back to continue its stream on this or another replica
// (docs/api.md, "Resuming a stream"; docs/operations.md for the key).
//
// A token is: one version byte, the serialized persona.internal.ResumeState
// (the checkpoint, the model's fingerprint, the time it was issued and a
// SHA-256 digest of the stream's SessionConfig), and an HMAC-SHA256 of both
// under a key the replicas share. Nothing in it is secret, but nothing in
// it can be changed: a token that does not verify is refused before it is
// parsed. About 3 KB on the default model; at most kMaxResumeTokenBytes.
//
// Immutable after Create; thread-safe.
#ifndef PERSONA_SERVER_RESUME_TOKEN_H_
#define PERSONA_SERVER_RESUME_TOKEN_H_

#include <cstddef>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "core/engine/session_checkpoint.h"
#include "proto/persona/v1/gesture_service.pb.h"

namespace persona::server {

inline constexpr size_t kMaxResumeTokenBytes = 64 * 1024;

// What a token gives back: where the stream resumes, and its id.
struct ResumedStream {
  engine::SessionCheckpoint checkpoint;
  std::string stream_id;
};
inline constexpr size_t kMinResumeKeyBytes = 32;

class ResumeTokens {
 public:
  // INVALID_ARGUMENT for a key shorter than kMinResumeKeyBytes or a
  // validity that is not positive.
  static absl::StatusOr<ResumeTokens> Create(std::string key, std::string model_fingerprint,
                                             double valid_for_seconds);

  // A signed token for `checkpoint` of stream `stream_id`, whose
  // SessionConfig has digest `config_digest` (SessionConfigDigest), issued
  // at `now`.
  std::string Issue(const engine::SessionCheckpoint& checkpoint, const std::string& config_digest,
                    const std::string& stream_id, absl::Time now) const;
  // The checkpoint in `token`, checked in this order: size and version
  // (INVALID_ARGUMENT), signature (INVALID_ARGUMENT: forged, corrupted or
  // signed with another key), model (FAILED_PRECONDITION: issued by a server
  // running other weights or precision), age (FAILED_PRECONDITION: expired,
  // or issued in the future beyond a few seconds of clock skew), and the
  // stream's configuration (INVALID_ARGUMENT: the SessionConfig differs from
  // the one the stream began with).
  absl::StatusOr<ResumedStream> Open(absl::string_view token, const std::string& config_digest,
                                     absl::Time now) const;

  double valid_for_seconds() const { return valid_for_seconds_; }

 private:
  ResumeTokens(std::string key, std::string model_fingerprint, double valid_for_seconds)
      : key_(std::move(key)), model_fingerprint_(std::move(model_fingerprint)),
        valid_for_seconds_(valid_for_seconds) {}
  std::string Mac(absl::string_view message) const;

  std::string key_;
  std::string model_fingerprint_;
  double valid_for_seconds_;
};

// SHA-256 of `config` serialized deterministically with `resume` cleared:
// what a resumed stream's config must match.
std::string SessionConfigDigest(const persona::v1::SessionConfig& config);

// The key in file `path` (its whole contents, at least kMinResumeKeyBytes);
// INVALID_ARGUMENT / NOT_FOUND naming the file otherwise.
absl::StatusOr<std::string> ReadResumeKeyFile(const std::string& path);
// kMinResumeKeyBytes from the system's random source: a key for one process
// (its tokens resume only on it). INTERNAL if the source fails.
absl::StatusOr<std::string> RandomResumeKey();

}  // namespace persona::server

#endif  // PERSONA_SERVER_RESUME_TOKEN_H_
