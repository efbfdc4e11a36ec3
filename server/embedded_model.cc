#include "server/embedded_model.h"

#ifdef PERSONA_HAS_EMBEDDED_MODEL
// Symbols defined by embedded_model.S (.incbin of models/default/).
extern "C" const char persona_embedded_config_start[];
extern "C" const char persona_embedded_config_end[];
extern "C" const char persona_embedded_weights_start[];
extern "C" const char persona_embedded_weights_end[];
#endif

namespace persona::server {

absl::string_view EmbeddedModelConfig() {
#ifdef PERSONA_HAS_EMBEDDED_MODEL
  return absl::string_view(persona_embedded_config_start,
                           persona_embedded_config_end - persona_embedded_config_start);
#else
  return {};
#endif
}

absl::string_view EmbeddedModelWeights() {
#ifdef PERSONA_HAS_EMBEDDED_MODEL
  return absl::string_view(persona_embedded_weights_start,
                           persona_embedded_weights_end - persona_embedded_weights_start);
#else
  return {};
#endif
}

}  // namespace persona::server
