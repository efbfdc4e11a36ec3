// GestureModel: the engine's view of a PersonaGest model. Torch-free, so the
// engine, server and their tests (which use a fake) never include libtorch.
//
// Thread-safety: none. Exactly one inference worker per device owns a
// GestureModel and makes every call on it (paper-size models are too big to
// duplicate per thread, and libtorch already parallelises each call).
#ifndef PERSONA_CORE_MODEL_GESTURE_MODEL_H_
#define PERSONA_CORE_MODEL_GESTURE_MODEL_H_

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/model/model_config.h"
#include "core/motion/motion_clip.h"
#include "core/motion/smplx_layout.h"

namespace persona::model {

// A session's encoded style reference (e.g. the global style tokens of a
// reference clip). Opaque to the engine but for the speakers it resembles;
// immutable and shareable.
class StyleCondition {
 public:
  virtual ~StyleCondition() = default;
  // The weight of each of the model's speakers (ModelConfig::speakers
  // order, summing to 1) in the content of the parts the references drive:
  // how closely their style resembles each speaker's. Empty when the model
  // has no speaker styles to compare with.
  const std::vector<float>& resembled_speakers() const { return resembled_speakers_; }

 protected:
  explicit StyleCondition(std::vector<float> resembled_speakers = {})
      : resembled_speakers_(std::move(resembled_speakers)) {}

 private:
  std::vector<float> resembled_speakers_;
};

// The parts a style reference gives the style of (indexed by
// motion::BodyPart). The face has no style layers: it is never styled.
using StyledParts = std::array<bool, motion::kNumBodyParts>;
inline constexpr StyledParts kAllStyledParts = {true, true, true, false};

// The longest style reference a model encodes: two minutes at 30 fps.
// Longer clips are refused (INVALID_ARGUMENT), never cut; a server's
// --max_style_frames may only be lower.
inline constexpr int kMaxStyleReferenceFrames = 30 * 120;

// The one check of a style reference clip, wherever one enters (the RPC
// edge with the server's --max_style_frames, the engine, the model):
// clip.Validate(name), then 4..max_frames frames. INVALID_ARGUMENT naming
// `name`.
absl::Status ValidateStyleClip(const motion::MotionClip& clip, absl::string_view name,
                               int max_frames = kMaxStyleReferenceFrames);

// A clip whose gestural style some parts follow.
struct StyleReference {
  motion::MotionClip clip;
  StyledParts parts = kAllStyledParts;
};

// One window of one session.
struct WindowRequest {
  int speaker_index = 0;
  // Null selects the speaker's default style, or none if it has none.
  std::shared_ptr<const StyleCondition> style;
  // window_frames x audio::kFrameFeatureDims features of the window's audio.
  std::vector<float> audio_features;
  // 100 Hz log-mel rows (x 80) spanning the window; needed only by the
  // Whisper speech encoder (GestureModel::needs_mel()).
  std::vector<float> mel_frames;
  // window_frames hashed word ids (0 = no word); empty = no transcript.
  std::vector<int32_t> word_ids;
  // Content tokens locked at the start of the window, per body part (the
  // sliding-window prefix). All parts lock the same number of tokens.
  std::array<std::vector<int32_t>, motion::kNumBodyParts> locked_tokens;
  // Style tokens locked over the same prefix, per styled body part (upper,
  // hands, lower; the face has none): locked_tokens[part].size() rows of
  // num_style_layers tokens, row-major, or empty to draw the prefix's style
  // afresh. Carrying them keeps the prefix's motion identical across the
  // handover (paper Appendix B.3 re-draws them; docs/model.md).
  std::array<std::vector<int32_t>, motion::kNumBodyParts> locked_style_tokens;
  DecodingOptions decoding;
  uint64_t seed = 0;
};

struct WindowResult {
  // window_frames x motion::kFrameFeatureDims, denormalised (data layout).
  std::vector<float> motion_features;
  // The window's content tokens per body part (tokens_per_window each).
  std::array<std::vector<int32_t>, motion::kNumBodyParts> content_tokens;
  // Its style tokens per styled part: tokens_per_window rows of
  // num_style_layers (empty for the face).
  std::array<std::vector<int32_t>, motion::kNumBodyParts> style_tokens;
};

// A style encoding in progress (GestureModel::BeginStyles). A long
// reference is encoded a slice at a time so that the one inference worker
// of a device can serve other sessions' windows between slices: a two-
// minute clip on the paper preset is 0.6 s of compute here, every
// session's stall if encoded at once. Refers to its model (must not outlive
// it); not thread-safe.
class StyleEncoding {
 public:
  virtual ~StyleEncoding() = default;
  // Encodes about `max_frames` more reference frames (at least one style
  // chunk); true once every reference is encoded.
  virtual absl::StatusOr<bool> Advance(int max_frames) = 0;
  // The encoded style; once, after Advance returned true.
  virtual absl::StatusOr<std::shared_ptr<const StyleCondition>> Finish() = 0;
};

// Where a batch's time went, for metrics and persona-bench.
struct BatchTimings {
  double total_seconds = 0;
  double speech_seconds = 0;
  double cmt_seconds = 0;
  double srt_seconds = 0;
  double decode_seconds = 0;
};

class GestureModel {
 public:
  virtual ~GestureModel() = default;

  virtual const ModelConfig& config() const = 0;
  virtual std::string device() const = 0;     // e.g. "cpu", "cuda:0"
  virtual std::string precision() const = 0;  // "fp32", "bf16"
  // Names the weights and precision: equal for two loads of the same model
  // file at the same precision, different otherwise (a resumed stream must
  // continue on the model that began it).
  virtual std::string fingerprint() const = 0;
  virtual bool needs_mel() const = 0;
  // SMPL-X shape (300 betas) of speaker `index`; zeros when unknown.
  virtual std::vector<float> SpeakerBetas(int index) const = 0;
  // The pose speaker `index` rests in (kFrameFeatureDims denormalised
  // features), where the avatar settles in long silences.
  virtual std::vector<float> RestPose(int index) const = 0;

  // Starts encoding a session's style references: each styled part (upper,
  // hands, lower) takes its style from the first reference that drives it;
  // parts none drives keep the speaker's own style. INVALID_ARGUMENT for no
  // references, a reference that drives no styled part, or a clip too short
  // (< 4 frames) or too long (> kMaxStyleReferenceFrames). The result does
  // not depend on the slices Advance is given.
  virtual absl::StatusOr<std::unique_ptr<StyleEncoding>> BeginStyles(
      absl::Span<const StyleReference> references) = 0;

  // All of it at once.
  absl::StatusOr<std::shared_ptr<const StyleCondition>> EncodeStyles(absl::Span<const StyleReference> references);

  // One clip driving every styled part.
  absl::StatusOr<std::shared_ptr<const StyleCondition>> EncodeStyle(const motion::MotionClip& clip) {
    const StyleReference reference{clip, kAllStyledParts};
    return EncodeStyles(absl::MakeConstSpan(&reference, 1));
  }

  // Generates a batch of windows in one pass through each network. Results
  // are in request order; a batched call equals per-request calls with the
  // same seeds. Requests may differ in every decoding option (profiles of
  // different step counts share the forward passes; a window leaves them
  // once its own steps are done). INVALID_ARGUMENT names the request and
  // field at fault.
  //
  // `between_steps`, when set, is called on the calling thread between the
  // decoding steps of a call that runs on that thread alone (the content
  // steps and the style layers of an unsplit call): the inference worker
  // serves the live windows that arrived meanwhile from it, so a long batch
  // window delays them by a step rather than by the whole window. It may
  // call GenerateWindows again; that time is in this call's timings.
  using BetweenSteps = std::function<void()>;
  virtual absl::StatusOr<std::vector<WindowResult>> GenerateWindows(absl::Span<const WindowRequest> requests,
                                                                    BatchTimings* timings,
                                                                    const BetweenSteps& between_steps) = 0;
  absl::StatusOr<std::vector<WindowResult>> GenerateWindows(absl::Span<const WindowRequest> requests,
                                                            BatchTimings* timings) {
    return GenerateWindows(requests, timings, BetweenSteps());
  }
};

// Hashes a word to the model's text vocabulary: 1 + FNV-1a(lowercase word)
// mod buckets, so ids are 1..buckets and 0 means "no word". Hashing instead
// of a vocabulary file means any word a client sends has an id.
int32_t HashWord(const std::string& word, int buckets);

}  // namespace persona::model

#endif  // PERSONA_CORE_MODEL_GESTURE_MODEL_H_
