#include "client/preview_assets.h"

#ifdef PERSONA_HAS_WEB_PREVIEW
extern "C" {
extern const char persona_preview_page_start[];
extern const char persona_preview_page_end[];
extern const char persona_preview_script_start[];
extern const char persona_preview_script_end[];
}
#endif

namespace persona::client {

#ifdef PERSONA_HAS_WEB_PREVIEW
bool HasPreviewAssets() { return true; }
absl::string_view PreviewPageTemplate() {
  return absl::string_view(persona_preview_page_start,
                           static_cast<size_t>(persona_preview_page_end - persona_preview_page_start));
}
absl::string_view PreviewScript() {
  return absl::string_view(persona_preview_script_start,
                           static_cast<size_t>(persona_preview_script_end - persona_preview_script_start));
}
#else
bool HasPreviewAssets() { return false; }
absl::string_view PreviewPageTemplate() { return {}; }
absl::string_view PreviewScript() { return {}; }
#endif

}  // namespace persona::client
