// The default model compiled into persona-server (models/default/ at build
// time), so the binary runs with no files beside it. Empty when the build
// had no models/default/ (then the server needs --model).
#ifndef PERSONA_SERVER_EMBEDDED_MODEL_H_
#define PERSONA_SERVER_EMBEDDED_MODEL_H_

#include "absl/strings/string_view.h"

namespace persona::server {

absl::string_view EmbeddedModelConfig();   // config.json
absl::string_view EmbeddedModelWeights();  // model.safetensors

}  // namespace persona::server

#endif  // PERSONA_SERVER_EMBEDDED_MODEL_H_
