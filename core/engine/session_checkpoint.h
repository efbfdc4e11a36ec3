// SessionCheckpoint: the small state a streaming session can be continued
// from after its connection drops, on this process or another replica with
// the same model (the server signs it into a resume token, server/
// resume_token.h; docs/api.md, "Resuming a stream").
//
// A Session takes one after decoded windows j, about one a second (every
// window of the quality and low-latency profiles, every 7th of the live one;
// FrameSink::OnCheckpoint, right after that window's final frames). A session opened from it decodes
// window j again with every content and style token locked to the ones it
// had: a window's motion is a function of its tokens and its audio, so this
// rebuilds exactly the overlap-add state the frames from next_frame on were
// blending, without carrying those frames. Window j + 1 then gets its
// locked prefix from window j and its seed from the session seed, as it
// would have without the reconnect. The audio comes again from the client:
// it re-sends its stream from ReplayInputSample() (about one window and a
// hop back) and its transcript words from ReplayStartSeconds(); the feature
// extractor's resume point makes the features of the re-sent audio equal
// the original's (bit for bit at 16 kHz; at other rates the resampler
// restarts ReplayMarginSeconds() early and the first samples it produces
// are dropped).
//
// Needs hop_frames >= crossfade_frames (both built-in profiles), so that
// only window j blends into the frames after it.
//
// Value type; thread-compatible.
#ifndef PERSONA_CORE_ENGINE_SESSION_CHECKPOINT_H_
#define PERSONA_CORE_ENGINE_SESSION_CHECKPOINT_H_

#include <array>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "core/audio/features.h"
#include "core/engine/frame_assembler.h"
#include "core/engine/window_plan.h"
#include "core/model/model_config.h"
#include "core/motion/smplx_layout.h"

namespace persona::engine {

struct SessionCheckpoint {
  uint64_t seed = 0;           // The session's (WindowSeed of it gives each window's).
  int64_t replay_window = 0;   // j: decoded again first, all tokens locked.
  int64_t next_frame = 0;      // Frames below it were delivered: ContributionBegin(j + 1).
  // Window j's content tokens per body part (tokens_per_window each) and
  // style tokens per styled part (tokens_per_window x num_style_layers,
  // row-major; empty for the face).
  std::array<std::vector<int32_t>, motion::kNumBodyParts> content_tokens;
  std::array<std::vector<int32_t>, motion::kNumBodyParts> style_tokens;
  // The extractor's state at frame max(0, WindowStart(j)), the first the
  // replayed window reads.
  audio::FeatureResumePoint features;
  // The post-processing filters after frame next_frame - 1.
  FrameAssemblerState assembler;
  // The final frames before next_frame that a handover offset continues
  // (FrameFinaliser::handover_history: two frames of kFrameFeatureDims,
  // oldest first; empty for plans without one).
  std::vector<float> handover_history;
  // Carried for the stream's summary: the first frame came before the drop.
  double first_frame_latency_seconds = 0;
};

// The checks a session makes before it takes a checkpoint: INVALID_ARGUMENT
// naming the field that does not fit `plan` and `config` (a checkpoint of
// another profile or model), FAILED_PRECONDITION for a plan that cannot
// resume (hop shorter than its crossfade).
absl::Status ValidateCheckpoint(const SessionCheckpoint& checkpoint, const WindowPlan& plan,
                                const model::ModelConfig& config);

// A session takes a checkpoint after every this many windows (k a multiple
// of it): about one a second at most, since the live profile's windows come
// 7.5 a second and a resume replays at most one more second of audio. A
// client holding the latest checkpoint has received at most this many hops
// of frames past its next_frame.
int64_t CheckpointIntervalWindows(const WindowPlan& plan);

// Where a resampled stream's replay starts before the features need it: the
// resampler's start-up transient dies out within it.
double ReplayMarginSeconds();
// The first sample (per channel) of the client's audio at `sample_rate_hz`
// a session resumed from `checkpoint` needs: at 16 kHz exactly the
// extractor's resume sample, otherwise the resampling margin earlier, on a
// sample that maps to a whole 16 kHz sample.
int64_t ReplayInputSample(const SessionCheckpoint& checkpoint, int sample_rate_hz);
// The 16 kHz sample that input sample `input_sample` at `sample_rate_hz`
// starts (exact for the samples ReplayInputSample returns).
int64_t InputSampleTo16k(int64_t input_sample, int sample_rate_hz);
// Transcript words ending after this time (seconds from the stream's
// start) are the ones the replayed windows read.
double ReplayStartSeconds(const SessionCheckpoint& checkpoint);

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_SESSION_CHECKPOINT_H_
