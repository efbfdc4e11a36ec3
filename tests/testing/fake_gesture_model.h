// FakeGestureModel: a deterministic, instant (or deliberately slow)
// GestureModel for engine and server tests, so they run without libtorch
// and can assert exact frame values.
//
// Each output frame depends only on that frame's own audio features:
// identity rotations, expressions[0] = kRmsGain * RMS, expressions[1] =
// log-mel mean, height 1 m, no translation. Overlapping windows therefore
// agree and overlap-add is invisible, which lets tests check alignment.
// Content tokens echo the locked prefix, then (hash of the token's audio)
// mod codes; style tokens likewise echo their locked prefix, then follow
// from the content token. With jitter, motion gets per-frame pseudo-random noise;
// with window_bias, each window's body rotations a constant offset that
// follows from its seed, so overlapping windows disagree.
//
// Thread-safe (the engine calls from its worker; tests read the log).
#ifndef PERSONA_TESTS_TESTING_FAKE_GESTURE_MODEL_H_
#define PERSONA_TESTS_TESTING_FAKE_GESTURE_MODEL_H_

#include <memory>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "core/model/gesture_model.h"
#include "core/motion/smplx_layout.h"

namespace persona::testing {

class FakeGestureModel : public model::GestureModel {
 public:
  static constexpr float kRmsGain = 10.0f;

  struct Options {
    absl::Duration latency_per_call = absl::ZeroDuration();  // Sleep per GenerateWindows.
    // Sleep per decoding step of the call's longest request (a slow model
    // whose calls a worker can interleave between steps).
    absl::Duration latency_per_step = absl::ZeroDuration();
    float jitter = 0.0f;  // Amplitude of per-frame noise on the body rotations.
    float window_bias = 0.0f;  // Largest per-window offset of the upper body's features.
    int num_speakers = 2;
    bool record_calls = true;  // Keep every request in log() (off for long streams).
    // A style encoding's Finish waits until this is notified (when set):
    // tests decide when a style reference finishes encoding. Must outlive
    // the model.
    absl::Notification* style_gate = nullptr;
    // Requests with this speaker index fail the call (INVALID_ARGUMENT), as
    // a request the real model rejects would; -1 = none.
    int refused_speaker_index = -1;
    // What every encoded style reference resembles
    // (StyleCondition::resembled_speakers); empty = nothing.
    std::vector<float> style_resembles;
  };

  // What one call saw, for assertions.
  struct Call {
    std::vector<model::WindowRequest> requests;
  };

  FakeGestureModel();
  explicit FakeGestureModel(const Options& options);

  const model::ModelConfig& config() const override { return config_; }
  std::string device() const override { return "fake"; }
  std::string precision() const override { return "fp32"; }
  std::string fingerprint() const override { return "fake-model"; }
  bool needs_mel() const override { return false; }
  std::vector<float> SpeakerBetas(int index) const override {
    return std::vector<float>(motion::kNumBetas, 0.01f * static_cast<float>(index + 1));
  }
  // The identity rotation everywhere, a closed jaw and no expression.
  std::vector<float> RestPose(int index) const override;
  // Encodes in slices of Advance's max_frames (each counted in the log).
  absl::StatusOr<std::unique_ptr<model::StyleEncoding>> BeginStyles(
      absl::Span<const model::StyleReference> references) override;
  // Calls between_steps before each of the longest request's decoding steps
  // but the first (after the call's latency_per_step, if any).
  using model::GestureModel::GenerateWindows;
  absl::StatusOr<std::vector<model::WindowResult>> GenerateWindows(absl::Span<const model::WindowRequest> requests,
                                                                   model::BatchTimings* timings,
                                                                   const BetweenSteps& between_steps) override;

  // Shared view of the calls made so far (the engine owns the model).
  struct Log {
    absl::Mutex mu;
    std::vector<Call> calls ABSL_GUARDED_BY(mu);
    int style_encodings ABSL_GUARDED_BY(mu) = 0;
    int style_slices ABSL_GUARDED_BY(mu) = 0;
  };
  std::shared_ptr<Log> log() const { return log_; }

  // The deterministic frame the fake outputs for one frame of audio features.
  static void FrameFor(const float* audio_features, float jitter, std::vector<float>* out);

 private:
  Options options_;
  model::ModelConfig config_;
  std::shared_ptr<Log> log_;
};

}  // namespace persona::testing

#endif  // PERSONA_TESTS_TESTING_FAKE_GESTURE_MODEL_H_
