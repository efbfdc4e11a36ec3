// WindowPlan: the sliding-window arithmetic of a streaming profile (paper
// Appendix B.3), with no state, threads or model.
//
// Window k spans frames [start(k), start(k) + W) with start(k) = k S - P.
// It contributes to the output over [ContributionBegin(k), start(k) + W):
// for k = 0 the whole window from frame 0 (after any pre-roll), else the
// last S + X frames, where X is the crossfade with the previous window. Contributions are blended with a
// shifted Hann envelope over the contribution span, normalised by the sum of
// envelopes. A frame is final once the next window's contribution begins
// after it.
//
// The quality profile is exactly the paper: W = 128, S = 96, X = W - S = 32,
// P = 0 (so every window contributes fully, K = ceil((T - W) / S) + 1).
// The low-latency profile puts the new frames at the end of the window: a
// pre-roll P = W - S of silence before the audio, a long locked prefix of
// (W - S) / downsample tokens, a short hop and a 12-frame crossfade. The
// crossfade is what hides the decoder's right edge: a window's last frames
// are decoded without right context, so they are blended into the next
// window's version of them (a 4-frame crossfade showed as a lurch every
// hop: acceleration in the band 1.6-1.9x elsewhere; 12 frames: 1.03-1.06,
// docs/training.md "Smooth motion").
// The live profile takes the low-latency layout to one new token a window
// (S = 4, no crossfade; of the 31 overlapping tokens the last is decoded
// again beside the new one, so 30 are locked): a frame is final as soon as
// the window that decodes it is, so it waits for at most a hop of audio. The
// face runs ahead of the body: the motion decoder sees about 13 tokens on
// each side, and a window's last frames, decoded without right context,
// move little and twitch (upper-body jitter 20 against the capture's 9), so
// a live frame takes its face from the window's end and its body from
// body_delay_frames earlier, where the window has that much right context:
// the lips follow the voice within the hop, the gestures trail it by the
// delay. Without a crossfade the body's handover is smoothed by an offset
// instead (handover_decay_frames > 0; the speech-driven face needs none, and
// an offset there blurred the lips): the new window's frames are shifted so
// that position and velocity continue the frames already final, and the
// shift decays to zero as a critically damped spring,
// d(n) = (d0 + (v0 + d0 / tau) n) exp(-n / tau), n frames after the last
// final frame. That costs no latency, and the output follows the new
// window's motion within a few tau (game engines call it inertialisation).
//
// Value type; thread-safe.
#ifndef PERSONA_CORE_ENGINE_WINDOW_PLAN_H_
#define PERSONA_CORE_ENGINE_WINDOW_PLAN_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"

namespace persona::engine {

struct WindowPlan {
  int window_frames = 128;     // W
  int hop_frames = 96;         // S
  int crossfade_frames = 32;   // X, at most W - S
  int preroll_frames = 0;      // P: silence frames before the audio
  int downsample = 4;          // Motion frames per content token
  // tau of the handover offset, in frames (0: none). Needs crossfade 0.
  double handover_decay_frames = 0;
  // How far the body features trail the face's: frame t's body is the
  // window's frame t - body_delay_frames (0: the same frame).
  int body_delay_frames = 0;
  // Tokens at the end of window k - 1's overlap that window k decodes again
  // instead of locking: a lookahead, so each token is decided beside that
  // many later ones (and their audio) rather than alone at the window's end.
  int redecoded_tokens = 0;

  absl::Status Validate() const;

  int64_t WindowStart(int64_t k) const { return k * hop_frames - preroll_frames; }
  int64_t WindowEnd(int64_t k) const { return WindowStart(k) + window_frames; }
  int64_t ContributionBegin(int64_t k) const;
  // Frames below this are final once window k has been blended in.
  int64_t FinalAfterWindow(int64_t k) const { return ContributionBegin(k + 1); }
  // Number of windows needed for `total_frames` frames: windows until one
  // reaches the end (at least one).
  int64_t WindowCount(int64_t total_frames) const;
  // Content tokens window k > 0 takes, locked, from window k - 1.
  int locked_prefix_tokens() const { return (window_frames - hop_frames) / downsample - redecoded_tokens; }
  // Token offset of window k's first token inside window k - 1.
  int hop_tokens() const { return hop_frames / downsample; }
  // Blend weight of window k at frame t (t inside its contribution span).
  double Envelope(int64_t k, int64_t t) const;
  // The longest a frame waits for audio before it is final: from the frame's
  // own time to the end of the window that finalises it, in seconds at
  // 30 fps (quality 4.27 s, low-latency 0.93 s, live 0.13 s), before compute
  // time.
  double AlgorithmicLatencySeconds() const;
};

// The built-in plans.
WindowPlan QualityPlan();
WindowPlan LowLatencyPlan();
WindowPlan LivePlan();

// The handover offset n frames after the last final frame (n >= 1), for an
// offset d0 and velocity offset v0 at that frame (n = 0).
double HandoverOffset(double d0, double v0, double decay_frames, int64_t n);

// Shifted Hann h(n) = 0.5 (1 - cos(2 pi (n + 1) / (L + 1))), n in [0, L):
// strictly positive, so the normalised blend never divides by zero.
double ShiftedHann(int64_t n, int64_t length);

}  // namespace persona::engine

#endif  // PERSONA_CORE_ENGINE_WINDOW_PLAN_H_
