// Shared pieces of the persona-client commands: the channel (with TLS when
// asked), deadlines, percentiles and the one-line JSON summary. Not
// thread-safe unless stated.
#ifndef PERSONA_CLIENT_CLIENT_COMMON_H_
#define PERSONA_CLIENT_CLIENT_COMMON_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "proto/persona/v1/gesture_service.pb.h"

namespace persona::client {

// A channel to --server, with TLS when --tls_ca (and mTLS with --tls_cert
// and --tls_key) are given.
absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel();

// MakeChannel() for a command: nullptr after printing why it could not be
// made.
std::shared_ptr<grpc::Channel> MakeChannelOrReport();

// The --timeout_seconds deadline from now.
std::chrono::system_clock::time_point UnaryDeadline();

// The p-th percentile (0..100) of `values` by linear interpolation; 0 if empty.
double Percentile(std::vector<double> values, double p);

// Fills GenerationOptions from --speaker, --style, --profile, --seed,
// --rotation and --omit_face.
absl::Status FillGenerationOptions(persona::v1::GenerationOptions* options);

// Reads a style reference file into `reference` by its extension: .npz
// (BEAT2) or .bvh. INVALID_ARGUMENT for another extension.
absl::Status ReadStyleReference(const std::string& path, persona::v1::StyleReference* reference);

// The styled parts a session's style comes from a reference for, as
// lower-case names ("upper", "hands", "lower").
std::vector<std::string> StyledPartNames(const persona::v1::SessionStarted& started);

// The known speakers a style reference resembled, "oliver 0.62, seth 0.21"
// (StreamSummary.style_speakers), or "" without them.
std::string ResembledSpeakersText(const persona::v1::StreamSummary& summary);

// True with --json: the command prints one JSON object as its last line.
bool JsonOutput();

}  // namespace persona::client

#endif  // PERSONA_CLIENT_CLIENT_COMMON_H_
