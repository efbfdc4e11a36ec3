// The browser preview (web/src): a page that plays motion as a 3-D skeleton
// with its audio in sync. From files, WritePreviewFolder writes a folder that
// opens from disk; live, PreviewServer (preview_server.h) serves the same
// page and the session's frames. Pure functions; thread-safe.
#ifndef PERSONA_CLIENT_PREVIEW_H_
#define PERSONA_CLIENT_PREVIEW_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/motion/motion_clip.h"

namespace persona::client {

// OK when this persona-client was built with the preview (three.js from
// web/node_modules); FAILED_PRECONDITION saying how to get it otherwise.
absl::Status CheckPreviewBuilt();

// index.html with `title` (HTML-escaped) in its status line.
std::string PreviewPage(absl::string_view title);

// motion.js: the global PERSONA_MOTION the page reads. `joint_positions` are
// frames x 55 x 3 metres (SmplxSkeleton::ForwardKinematics); `audio_file` a
// path relative to the page, or "" for none. With `live_url` (a ws:// URL)
// the page takes its frames from there instead and `joint_positions` is
// ignored.
std::string PreviewMotionScript(const std::vector<float>& joint_positions, double frame_rate_hz,
                                const std::string& audio_file, const std::string& live_url);

// Writes dir/index.html, preview.js, motion.js, the audio (copied as
// audio.EXT; `audio_path` may be "") and contact_sheet.png (the skeleton
// every 0.5 s, ten seconds a row, at most a minute). Creates `dir`.
absl::Status WritePreviewFolder(const std::string& dir, const motion::MotionClip& clip,
                                const std::string& audio_path, const std::string& title);

}  // namespace persona::client

#endif  // PERSONA_CLIENT_PREVIEW_H_
