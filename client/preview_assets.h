// The browser preview's files compiled into persona-client (web/ at build
// time): the page template and the script (the preview bundled with
// three.js). Empty when the build had no web/node_modules.
#ifndef PERSONA_CLIENT_PREVIEW_ASSETS_H_
#define PERSONA_CLIENT_PREVIEW_ASSETS_H_

#include "absl/strings/string_view.h"

namespace persona::client {

bool HasPreviewAssets();
absl::string_view PreviewPageTemplate();  // web/src/index.html; "@TITLE@" marks the title.
absl::string_view PreviewScript();        // build/web/preview.js

}  // namespace persona::client

#endif  // PERSONA_CLIENT_PREVIEW_ASSETS_H_
