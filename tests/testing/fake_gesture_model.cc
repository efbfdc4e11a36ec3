#include "tests/testing/fake_gesture_model.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/audio/features.h"
#include "core/motion/body_parts.h"
#include "core/motion/smplx_layout.h"
#include "core/util/status_macros.h"

namespace persona::testing {
namespace {

class FakeStyle : public model::StyleCondition {
 public:
  explicit FakeStyle(std::vector<float> resembles) : StyleCondition(std::move(resembles)) {}
};

uint32_t HashBytes(const void* data, size_t size) {
  uint32_t hash = 2166136261u;
  const auto* bytes = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) hash = (hash ^ bytes[i]) * 16777619u;
  return hash;
}

}  // namespace

FakeGestureModel::FakeGestureModel() : FakeGestureModel(Options{}) {}

FakeGestureModel::FakeGestureModel(const Options& options)
    : options_(options), config_(model::SmallConfig()), log_(std::make_shared<Log>()) {
  config_.name = "fake";
  config_.speakers.clear();
  for (int i = 0; i < options.num_speakers; ++i) {
    config_.speakers.push_back({std::to_string(i + 1), "speaker" + std::to_string(i + 1), false});
  }
  config_.default_speaker_id = "1";
}

std::vector<float> FakeGestureModel::RestPose(int index) const {
  std::vector<float> features(motion::kFrameFeatureDims, 0.0f);
  motion::PoseToFeatureFrame(std::vector<float>(motion::kPoseDims, 0.0f).data(),
                             std::vector<float>(motion::kNumExpressions, 0.0f).data(), features.data());
  return features;
}

namespace {

// Counts its slices in the log; Finish waits for the style gate.
class FakeStyleEncoding : public model::StyleEncoding {
 public:
  FakeStyleEncoding(int frames, std::vector<float> resembles, absl::Notification* gate,
                    std::shared_ptr<FakeGestureModel::Log> log)
      : frames_left_(frames), resembles_(std::move(resembles)), gate_(gate), log_(std::move(log)) {}

  absl::StatusOr<bool> Advance(int max_frames) override {
    {
      absl::MutexLock lock(&log_->mu);
      ++log_->style_slices;
    }
    frames_left_ -= std::max(max_frames, 1);
    return frames_left_ <= 0;
  }
  absl::StatusOr<std::shared_ptr<const model::StyleCondition>> Finish() override {
    if (gate_ != nullptr) gate_->WaitForNotification();
    return std::make_shared<FakeStyle>(resembles_);
  }

 private:
  int64_t frames_left_;
  std::vector<float> resembles_;
  absl::Notification* gate_;
  std::shared_ptr<FakeGestureModel::Log> log_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<model::StyleEncoding>> FakeGestureModel::BeginStyles(
    absl::Span<const model::StyleReference> references) {
  {
    absl::MutexLock lock(&log_->mu);
    ++log_->style_encodings;
  }
  int frames = 0;
  for (const model::StyleReference& reference : references) {
    PERSONA_RETURN_IF_ERROR(model::ValidateStyleClip(reference.clip, "style reference"));
    frames += reference.clip.num_frames;
  }
  return std::make_unique<FakeStyleEncoding>(frames, options_.style_resembles, options_.style_gate, log_);
}

void FakeGestureModel::FrameFor(const float* audio_features, float jitter, std::vector<float>* out) {
  out->assign(motion::kFrameFeatureDims, 0.0f);
  // Identity rot6d = first two rows of I: [1 0 0 0 1 0] for every joint.
  const int rotation_dims = motion::kFrameFeatureDims - motion::kNumExpressions;
  const uint32_t noise_seed = HashBytes(audio_features, audio::kFrameFeatureDims * sizeof(float));
  for (int d = 0; d < rotation_dims; d += 6) {
    (*out)[d] = 1.0f;
    (*out)[d + 4] = 1.0f;
  }
  if (jitter > 0) {
    for (int d = 0; d < motion::PartDims(motion::BodyPart::kUpper); ++d) {
      const uint32_t h = (noise_seed ^ static_cast<uint32_t>(d * 2654435761u)) * 16777619u;
      (*out)[d] += jitter * (static_cast<float>(h % 2001) / 1000.0f - 1.0f);
    }
  }
  const int lower = motion::PartOffset(motion::BodyPart::kLower);
  (*out)[lower + 54] = 0.0f;  // dx
  (*out)[lower + 55] = 1.0f;  // y: height
  (*out)[lower + 56] = 0.0f;  // dz
  const int face = motion::PartOffset(motion::BodyPart::kFace);
  float mel_mean = 0;
  for (int m = 0; m < audio::kNumMels; ++m) mel_mean += audio_features[m];
  (*out)[face + 6] = kRmsGain * audio_features[audio::kRmsFeature];
  (*out)[face + 7] = mel_mean / audio::kNumMels;
}

absl::StatusOr<std::vector<model::WindowResult>> FakeGestureModel::GenerateWindows(
    absl::Span<const model::WindowRequest> requests, model::BatchTimings* timings,
    const BetweenSteps& between_steps) {
  if (options_.latency_per_call > absl::ZeroDuration()) absl::SleepFor(options_.latency_per_call);
  // Every call is logged, the refused ones too.
  {
    absl::MutexLock lock(&log_->mu);
    if (options_.record_calls) {
      log_->calls.push_back(Call{std::vector<model::WindowRequest>(requests.begin(), requests.end())});
    } else {
      log_->calls.push_back(Call{});
    }
  }
  // The contract the worker must keep, checked as the real model does.
  for (const model::WindowRequest& request : requests) PERSONA_RETURN_IF_ERROR(model::ValidateDecoding(request.decoding));
  int steps = 0;
  for (const model::WindowRequest& request : requests) steps = std::max(steps, request.decoding.steps);
  for (int step = 0; step < steps; ++step) {
    if (step > 0 && between_steps) between_steps();
    if (options_.latency_per_step > absl::ZeroDuration()) absl::SleepFor(options_.latency_per_step);
  }
  const int frames = config_.window_frames, tokens = config_.tokens_per_window();
  std::vector<model::WindowResult> results;
  std::vector<float> row;
  for (const model::WindowRequest& request : requests) {
    if (request.audio_features.size() != static_cast<size_t>(frames) * audio::kFrameFeatureDims) {
      return absl::InvalidArgumentError("fake: bad audio_features size");
    }
    if (request.speaker_index == options_.refused_speaker_index) {
      return absl::InvalidArgumentError(absl::StrCat("fake: speaker index ", request.speaker_index, " refused"));
    }
    model::WindowResult result;
    result.motion_features.reserve(static_cast<size_t>(frames) * motion::kFrameFeatureDims);
    for (int t = 0; t < frames; ++t) {
      FrameFor(request.audio_features.data() + t * audio::kFrameFeatureDims, options_.jitter, &row);
      if (options_.window_bias != 0) {
        const float bias = options_.window_bias * (static_cast<float>(request.seed % 9) / 4.0f - 1.0f);
        for (int d = 0; d < motion::PartDims(motion::BodyPart::kUpper); ++d) row[d] += bias;
      }
      result.motion_features.insert(result.motion_features.end(), row.begin(), row.end());
    }
    for (int part = 0; part < motion::kNumBodyParts; ++part) {
      std::vector<int32_t>& ids = result.content_tokens[part];
      ids = request.locked_tokens[part];
      for (int j = static_cast<int>(ids.size()); j < tokens; ++j) {
        const float* audio = request.audio_features.data() + j * 4 * audio::kFrameFeatureDims;
        const uint32_t h = HashBytes(audio, 4 * audio::kFrameFeatureDims * sizeof(float)) + part;
        ids.push_back(static_cast<int32_t>(h % static_cast<uint32_t>(config_.rvq.num_codes)));
      }
      if (part == motion::kNumBodyParts - 1) continue;  // The face has no style layers.
      std::vector<int32_t>& style = result.style_tokens[part];
      style = request.locked_style_tokens[part];
      const int layers = config_.rvq.num_style_layers();
      for (int j = static_cast<int>(style.size()) / layers; j < tokens; ++j) {
        for (int l = 0; l < layers; ++l) {
          style.push_back(static_cast<int32_t>((static_cast<uint32_t>(ids[j]) * 31u + l + 7u * part) %
                                               static_cast<uint32_t>(config_.rvq.num_codes)));
        }
      }
    }
    results.push_back(std::move(result));
  }
  if (timings != nullptr) *timings = model::BatchTimings{};
  return results;
}

}  // namespace persona::testing
