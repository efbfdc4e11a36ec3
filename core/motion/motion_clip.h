// One SMPL-X motion sequence as BEAT2 stores it (smplxflame_30/<id>.npz),
// and its npz reader and writer. Files we write have BEAT2's keys and dtypes:
// poses f4 (T,165), expressions f8 (T,100), trans f8 (T,3), betas f4 (B,),
// model and gender '<U' strings, mocap_frame_rate int32 scalar, so they
// load with np.load and the usual SMPL-X / EMAGE tooling.
#ifndef PERSONA_CORE_MOTION_MOTION_CLIP_H_
#define PERSONA_CORE_MOTION_MOTION_CLIP_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/motion/smplx_layout.h"
#include "core/util/npy.h"

namespace persona::motion {

// A motion clip: per-frame SMPL-X pose (axis-angle, radians), FLAME
// expressions and root translation (metres), plus the body shape. A value
// type; not synchronised.
struct MotionClip {
  int num_frames = 0;
  std::vector<float> poses;        // num_frames * 165 axis-angle.
  std::vector<float> expressions;  // num_frames * 100.
  std::vector<double> trans;       // num_frames * 3, metres.
  std::vector<float> betas;        // Shape coefficients; BEAT2 has 300.
  std::string model = "smplx2020";
  std::string gender = "neutral";
  int frame_rate_hz = 30;

  // OK when every array has the size num_frames implies, betas has at most
  // 300 values, the frame rate is positive and no value is NaN or Inf.
  // INVALID_ARGUMENT otherwise, the message starting with `name` and naming
  // the array (and frame) at fault.
  absl::Status Validate(absl::string_view name) const;
};

// Reads a BEAT2 motion npz. 'poses' (T,165) is required (f4 or f8).
// 'expressions' (T,100) and 'trans' (T,3) are filled with zeros, with a
// warning in the log, only when the key is absent; 'betas' likewise (300
// zeros). A present key with the wrong shape or a non-numeric dtype, NaN/Inf
// values, or a corrupt zip are INVALID_ARGUMENT naming the file and key.
// 'model', 'gender' and 'mocap_frame_rate' keep their defaults when absent.
absl::StatusOr<MotionClip> ReadBeat2Npz(const std::string& path);
absl::StatusOr<MotionClip> ReadBeat2NpzBytes(absl::string_view bytes, absl::string_view name,
                                             const NpzLimits& limits = {});
// The most a BEAT2 npz of `max_frames` frames holds (poses, expressions and
// trans as float64, betas, strings, npy headers): a bound for untrusted files.
NpzLimits Beat2NpzLimitsForFrames(int64_t max_frames);

// Validates `clip` and writes it with BEAT2's keys and dtypes.
absl::Status WriteBeat2Npz(const std::string& path, const MotionClip& clip);
absl::StatusOr<std::string> WriteBeat2NpzBytes(const MotionClip& clip);

// Builds a BEAT2 npz's arrays frame by frame, straight into the bytes the
// file holds (BEAT2's keys and dtypes, as WriteBeat2NpzBytes writes), so a
// long result is held once: 1484 bytes per frame. Finish hands them over
// for WriteNpzBytes or WriteNpzChunks. A value type; not synchronised.
class Beat2NpzBuilder {
 public:
  // Bytes held per frame: poses f4, expressions f8, trans f8.
  static constexpr int64_t kBytesPerFrame = kPoseDims * 4 + kNumExpressions * 8 + 3 * 8;

  // One frame: 165 axis-angle pose values, 100 expressions, 3 translation
  // values (metres). Non-finite values are refused at Finish.
  void AddFrame(const float* poses165, const float* expressions100, const float* trans3);
  void AddFrame(const float* poses165, const float* expressions100, const double* trans3);
  int64_t num_frames() const { return num_frames_; }
  // Room for `frames` frames in all, so that growing never holds an array
  // twice (reallocation copies) when the length is known ahead.
  void Reserve(int64_t frames);
  // The npz contents; the builder is empty afterwards. INVALID_ARGUMENT for
  // NaN/Inf values or more than 300 betas.
  absl::StatusOr<NpzContents> Finish(absl::Span<const float> betas, const std::string& model = "smplx2020",
                                     const std::string& gender = "neutral", int frame_rate_hz = 30);

 private:
  template <typename Trans>
  void Add(const float* poses165, const float* expressions100, const Trans* trans3);

  int64_t num_frames_ = 0;
  bool finite_ = true;
  std::string poses_, expressions_, trans_;
};

// A clip of `num_frames` frames, all zero (rest pose at the origin), with
// 300 zero betas.
MotionClip ZeroMotionClip(int num_frames);

// Frames [begin, end) of `clip` (clamped to the clip).
MotionClip SliceMotionClip(const MotionClip& clip, int begin, int end);

// Which body parts (indexed by BodyPart) `clip` captured: a part whose
// rotations are exactly zero in every frame (the face: and whose
// expressions are) was not, e.g. the hands of a video fit or the face of
// mocap imported into BEAT2's layout. Real capture never rests exactly.
std::array<bool, kNumBodyParts> CapturedParts(const MotionClip& clip);

}  // namespace persona::motion

#endif  // PERSONA_CORE_MOTION_MOTION_CLIP_H_
