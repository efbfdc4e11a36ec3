#include "server/resume_token.h"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <openssl/rand.h>

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "core/util/file_io.h"
#include "core/util/status_macros.h"
#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"
#include "proto/persona/internal/resume_state.pb.h"

namespace persona::server {
namespace {

constexpr char kFormatVersion = 1;
constexpr size_t kMacBytes = 32;  // HMAC-SHA256
// A token issued this far in the future still opens (replicas' clocks differ).
constexpr double kClockSkewSeconds = 5.0;

std::string Sha256(absl::string_view bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(bytes.data(), bytes.size(), digest, &length, EVP_sha256(), nullptr);
  return std::string(reinterpret_cast<const char*>(digest), length);
}

persona::internal::ResumeState ToProto(const engine::SessionCheckpoint& checkpoint) {
  persona::internal::ResumeState state;
  state.set_seed(checkpoint.seed);
  state.set_replay_window(checkpoint.replay_window);
  state.set_next_frame(checkpoint.next_frame);
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    persona::internal::PartTokens* tokens = state.add_parts();
    tokens->mutable_content()->Add(checkpoint.content_tokens[part].begin(), checkpoint.content_tokens[part].end());
    tokens->mutable_style()->Add(checkpoint.style_tokens[part].begin(), checkpoint.style_tokens[part].end());
  }
  state.set_feature_frame(checkpoint.features.frame);
  state.set_running_max_log10(checkpoint.features.running_max_log10);
  state.mutable_previous_row()->Add(checkpoint.features.previous_row.begin(), checkpoint.features.previous_row.end());
  const engine::FrameAssemblerState& assembler = checkpoint.assembler;
  state.set_assembler_first(assembler.first);
  state.set_position_x(assembler.position_x);
  state.set_position_z(assembler.position_z);
  state.set_silent_run(assembler.silent_run);
  state.set_idle_weight(assembler.idle_weight);
  state.mutable_smoothed()->Add(assembler.smoothed.begin(), assembler.smoothed.end());
  state.mutable_handover_history()->Add(checkpoint.handover_history.begin(), checkpoint.handover_history.end());
  state.set_first_frame_latency_seconds(checkpoint.first_frame_latency_seconds);
  return state;
}

absl::StatusOr<engine::SessionCheckpoint> FromProto(const persona::internal::ResumeState& state) {
  if (state.parts_size() != motion::kNumBodyParts) {
    return absl::InvalidArgumentError(
        absl::StrCat("resume token holds ", state.parts_size(), " body parts, not ", motion::kNumBodyParts));
  }
  engine::SessionCheckpoint checkpoint;
  checkpoint.seed = state.seed();
  checkpoint.replay_window = state.replay_window();
  checkpoint.next_frame = state.next_frame();
  for (int part = 0; part < motion::kNumBodyParts; ++part) {
    checkpoint.content_tokens[part].assign(state.parts(part).content().begin(), state.parts(part).content().end());
    checkpoint.style_tokens[part].assign(state.parts(part).style().begin(), state.parts(part).style().end());
  }
  checkpoint.features.frame = state.feature_frame();
  checkpoint.features.running_max_log10 = state.running_max_log10();
  checkpoint.features.previous_row.assign(state.previous_row().begin(), state.previous_row().end());
  engine::FrameAssemblerState& assembler = checkpoint.assembler;
  assembler.first = state.assembler_first();
  assembler.position_x = state.position_x();
  assembler.position_z = state.position_z();
  assembler.silent_run = state.silent_run();
  assembler.idle_weight = state.idle_weight();
  assembler.smoothed.assign(state.smoothed().begin(), state.smoothed().end());
  checkpoint.handover_history.assign(state.handover_history().begin(), state.handover_history().end());
  checkpoint.first_frame_latency_seconds = state.first_frame_latency_seconds();
  return checkpoint;
}

}  // namespace

absl::StatusOr<ResumeTokens> ResumeTokens::Create(std::string key, std::string model_fingerprint,
                                                  double valid_for_seconds) {
  if (key.size() < kMinResumeKeyBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("the resume key has ", key.size(), " bytes; it needs at least ", kMinResumeKeyBytes));
  }
  if (!(valid_for_seconds > 0) || !std::isfinite(valid_for_seconds)) {
    return absl::InvalidArgumentError(absl::StrCat("resume token validity ", valid_for_seconds, " s must be > 0"));
  }
  return ResumeTokens(std::move(key), std::move(model_fingerprint), valid_for_seconds);
}

std::string ResumeTokens::Mac(absl::string_view message) const {
  unsigned char mac[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  HMAC(EVP_sha256(), key_.data(), static_cast<int>(key_.size()), reinterpret_cast<const unsigned char*>(message.data()),
       message.size(), mac, &length);
  return std::string(reinterpret_cast<const char*>(mac), length);
}

std::string ResumeTokens::Issue(const engine::SessionCheckpoint& checkpoint, const std::string& config_digest,
                                const std::string& stream_id, absl::Time now) const {
  persona::internal::ResumeState state = ToProto(checkpoint);
  state.set_stream_id(stream_id);
  state.set_model_fingerprint(model_fingerprint_);
  state.set_issued_at_unix_ms(absl::ToUnixMillis(now));
  state.set_config_digest(config_digest);
  std::string token(1, kFormatVersion);
  state.AppendToString(&token);
  token += Mac(token);
  return token;
}

absl::StatusOr<ResumedStream> ResumeTokens::Open(absl::string_view token, const std::string& config_digest,
                                                 absl::Time now) const {
  if (token.size() > kMaxResumeTokenBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("resume token of ", token.size(), " bytes is longer than any this server issues (",
                     kMaxResumeTokenBytes, ")"));
  }
  if (token.size() < 1 + kMacBytes) return absl::InvalidArgumentError("resume token is truncated");
  if (token[0] != kFormatVersion) {
    return absl::InvalidArgumentError(absl::StrCat("resume token format ", static_cast<int>(token[0]),
                                                   " is not one this server reads (", int{kFormatVersion}, ")"));
  }
  const absl::string_view signed_part = token.substr(0, token.size() - kMacBytes);
  const std::string expected = Mac(signed_part);
  if (CRYPTO_memcmp(expected.data(), token.data() + signed_part.size(), kMacBytes) != 0) {
    return absl::InvalidArgumentError(
        "resume token does not verify: it was changed, truncated, or signed with another server's key "
        "(replicas must share --resume_key_file)");
  }
  persona::internal::ResumeState state;
  if (!state.ParseFromArray(signed_part.data() + 1, static_cast<int>(signed_part.size() - 1))) {
    return absl::InvalidArgumentError("resume token does not parse");
  }
  if (state.model_fingerprint() != model_fingerprint_) {
    return absl::FailedPreconditionError(absl::StrCat("resume token was issued for model ", state.model_fingerprint(),
                                                      "; this server runs ", model_fingerprint_,
                                                      " (a stream resumes only on the model and precision it began on)"));
  }
  const double age = absl::ToDoubleSeconds(now - absl::FromUnixMillis(state.issued_at_unix_ms()));
  if (age > valid_for_seconds_) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "resume token expired: issued %.1f s ago, tokens last %.1f s (resume_window_seconds)", age, valid_for_seconds_));
  }
  if (age < -kClockSkewSeconds) {
    return absl::FailedPreconditionError(
        absl::StrFormat("resume token was issued %.1f s in the future (replica clocks disagree)", -age));
  }
  if (state.config_digest() != config_digest) {
    return absl::InvalidArgumentError(
        "resume: the SessionConfig's audio and options differ from those the stream began with");
  }
  PERSONA_ASSIGN_OR_RETURN(engine::SessionCheckpoint checkpoint, FromProto(state));
  return ResumedStream{std::move(checkpoint), state.stream_id()};
}

std::string SessionConfigDigest(const persona::v1::SessionConfig& config) {
  persona::v1::SessionConfig stripped = config;
  stripped.clear_resume();
  std::string bytes;
  {
    google::protobuf::io::StringOutputStream output(&bytes);
    google::protobuf::io::CodedOutputStream coded(&output);
    coded.SetSerializationDeterministic(true);
    stripped.SerializeToCodedStream(&coded);
  }
  return Sha256(bytes);
}

absl::StatusOr<std::string> ReadResumeKeyFile(const std::string& path) {
  PERSONA_ASSIGN_OR_RETURN(std::string key, ReadFileToString(path));
  if (key.size() < kMinResumeKeyBytes) {
    return absl::InvalidArgumentError(absl::StrCat("resume key file ", path, " holds ", key.size(),
                                                   " bytes; it needs at least ", kMinResumeKeyBytes,
                                                   " (e.g. head -c 32 /dev/urandom)"));
  }
  return key;
}

absl::StatusOr<std::string> RandomResumeKey() {
  std::string key(kMinResumeKeyBytes, '\0');
  if (RAND_bytes(reinterpret_cast<unsigned char*>(key.data()), static_cast<int>(key.size())) != 1) {
    return absl::InternalError("cannot draw a random resume key (OpenSSL RAND_bytes failed)");
  }
  return key;
}

}  // namespace persona::server
