// Conversions between the public API's messages (proto/persona/v1) and the
// engine's types. Every client-controlled field is validated here, and every
// error names the field: this is where bad input becomes INVALID_ARGUMENT.
// Stateless functions; thread-safe.
#ifndef PERSONA_SERVER_PROTO_CONVERT_H_
#define PERSONA_SERVER_PROTO_CONVERT_H_

#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/engine.h"
#include "core/engine/frame_sink.h"
#include "proto/persona/v1/gesture_service.pb.h"
#include "server/server_options.h"

namespace persona::server {

// The session options for a stream: audio format, then the shared
// generation options.
absl::StatusOr<engine::SessionOptions> SessionOptionsFromProto(const persona::v1::SessionConfig& config,
                                                               const engine::Engine& engine,
                                                               const ServerOptions& limits);

// Fills speaker, style references (style and part_styles, imported and
// checked: errors name the field), profile and seed of `options` from `proto`.
absl::Status ApplyGenerationOptions(const persona::v1::GenerationOptions& proto, const engine::Engine& engine,
                                    const ServerOptions& limits, engine::SessionOptions* options);

// Whether `proto` carries a style reference (style or part_styles): reading
// one parses, retargets and checks a clip, too slow for a callback thread.
inline bool HasStyleReference(const persona::v1::GenerationOptions& proto) {
  return proto.has_style() || proto.part_styles_size() > 0;
}

// Transcript words; INVALID_ARGUMENT for negative or reversed times.
absl::StatusOr<std::vector<engine::WordTiming>> WordsFromProto(const persona::v1::WordTimings& words);

persona::v1::ChannelLayout LayoutFor(const persona::v1::OutputOptions& output);

persona::v1::SessionStarted MakeSessionStarted(const std::string& session_id, const engine::Engine& engine,
                                               const engine::SessionOptions& options,
                                               const persona::v1::OutputOptions& output);

// Appends `frames` to `out` in the layout `output` asks for.
void AppendFrames(const std::vector<engine::OutputFrame>& frames, const persona::v1::OutputOptions& output,
                  persona::v1::MotionFrames* out);

persona::v1::StreamSummary MakeSummary(const engine::SessionSummary& summary, const model::ModelConfig& config);

persona::v1::ModelInfo MakeModelInfo(const engine::Engine& engine, const ServerOptions& options);

}  // namespace persona::server

#endif  // PERSONA_SERVER_PROTO_CONVERT_H_
