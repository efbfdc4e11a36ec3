#include "tools/bench/model_bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include <torch/csrc/autograd/profiler_legacy.h>

#include "core/audio/features.h"
#include "core/model/torch_gesture_model.h"
#include "core/model/torch_runtime.h"
#include "core/motion/smplx_layout.h"
#include "core/util/blas_info.h"
#include "core/util/status_macros.h"
#include "tools/bench/bench_report.h"

namespace persona::bench {
namespace {

double Median(std::vector<double> values) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

std::vector<model::WindowRequest> MakeRequests(const model::ModelConfig& config, int batch, int locked_tokens,
                                               int steps, int round) {
  std::vector<model::WindowRequest> requests(batch);
  for (int b = 0; b < batch; ++b) {
    model::WindowRequest& r = requests[b];
    r.speaker_index = b % config.num_speakers();
    r.audio_features.resize(static_cast<size_t>(config.window_frames) * audio::kFrameFeatureDims);
    for (size_t i = 0; i < r.audio_features.size(); ++i) {
      r.audio_features[i] = static_cast<float>(std::sin(0.013 * static_cast<double>(i) + b + round));
    }
    if (config.speech.kind == "whisper_base") {
      r.mel_frames.assign(static_cast<size_t>(config.window_frames) * 10 / 3 * audio::kNumMels, -0.5f);
    }
    for (auto& tokens : r.locked_tokens) {
      for (int t = 0; t < locked_tokens; ++t) tokens.push_back((t * 13 + b) % config.rvq.num_codes);
    }
    r.decoding = config.generation;
    r.decoding.steps = steps;
    r.seed = 1000 * round + b;
  }
  return requests;
}

motion::MotionClip ReferenceClip(int frames) {
  motion::MotionClip clip;
  clip.num_frames = frames;
  clip.poses.resize(static_cast<size_t>(frames) * motion::kPoseDims);
  for (size_t i = 0; i < clip.poses.size(); ++i) clip.poses[i] = 0.1f * std::sin(0.07f * i);
  clip.expressions.assign(static_cast<size_t>(frames) * motion::kNumExpressions, 0.0f);
  clip.trans.assign(static_cast<size_t>(frames) * 3, 0.0);
  for (int t = 0; t < frames; ++t) clip.trans[t * 3 + 1] = 1.3;
  clip.betas.assign(motion::kNumBetas, 0.0f);
  return clip;
}

}  // namespace

absl::Status RunModelBench(const ModelBenchOptions& options) {
  PERSONA_ASSIGN_OR_RETURN(model::ModelConfig config, model::PresetConfig(options.preset));
  config.speakers = {{"1", "bench", false}, {"2", "bench2", false}};
  config.default_speaker_id = "1";
  if (!options.speech_encoder.empty()) config.speech.kind = options.speech_encoder;
  PERSONA_RETURN_IF_ERROR(model::ConfigureTorchRuntime(options.threads, options.blas_threads));
  model::ModelLoadOptions load;
  load.device = options.device;
  load.precision = options.precision;
  PERSONA_ASSIGN_OR_RETURN(auto gesture_model, model::CreateRandomGestureModel(config, 1, load));
  const int steps = options.steps > 0 ? options.steps : config.generation.steps;

  // Warm-up: allocator, thread pools and lazy kernels.
  PERSONA_RETURN_IF_ERROR(
      gesture_model->GenerateWindows(MakeRequests(config, options.batch, options.locked_tokens, steps, 0), nullptr)
          .status());

  std::unique_ptr<torch::autograd::profiler::RecordProfile> trace;
  if (!options.trace_path.empty()) trace = std::make_unique<torch::autograd::profiler::RecordProfile>(options.trace_path);
  std::vector<double> total, speech, cmt, srt, decode, encode;
  for (int round = 1; round <= options.windows; ++round) {
    model::BatchTimings timings;
    PERSONA_RETURN_IF_ERROR(
        gesture_model
            ->GenerateWindows(MakeRequests(config, options.batch, options.locked_tokens, steps, round), &timings)
            .status());
    const double per_window = 1.0 / options.batch;
    total.push_back(timings.total_seconds * per_window);
    speech.push_back(timings.speech_seconds * per_window);
    cmt.push_back(timings.cmt_seconds * per_window);
    srt.push_back(timings.srt_seconds * per_window);
    decode.push_back(timings.decode_seconds * per_window);
    const auto start = std::chrono::steady_clock::now();
    PERSONA_RETURN_IF_ERROR(gesture_model->EncodeStyle(ReferenceClip(config.window_frames)).status());
    encode.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }

  trace.reset();
  const double window_seconds = config.window_frames / 30.0;
  const double hop_seconds = options.hop_frames / 30.0;
  const model::TorchRuntimeInfo runtime = model::GetTorchRuntimeInfo();
  BenchReport report("model");
  report.Add("preset", options.preset);
  report.Add("speech_encoder", config.speech.kind);
  report.Add("precision", options.precision);
  report.Add("device", options.device);
  report.Add("threads", runtime.intra_op_threads);
  report.Add("blas_threads", DetectBlas().threads);
  report.Add("omp_wait_policy_passive", runtime.omp_wait_policy_passive);
  report.Add("batch", options.batch);
  report.Add("steps", steps);
  report.Add("locked_tokens", options.locked_tokens);
  report.Add("windows_measured", options.windows);
  report.Add("window_seconds_median", Median(total));
  report.Add("speech_seconds_median", Median(speech));
  report.Add("rvq_encode_seconds_median", Median(encode));
  report.Add("cmt_seconds_median", Median(cmt));
  report.Add("srt_seconds_median", Median(srt));
  report.Add("rvq_decode_seconds_median", Median(decode));
  // Seconds of compute per second of motion: over the whole window (the
  // paper's offline figure) and over the new frames of a streaming hop.
  report.Add("compute_per_motion_second", Median(total) / window_seconds);
  report.Add("compute_per_motion_second_streaming", Median(total) / hop_seconds);
  report.Add("realtime_speedup", window_seconds / Median(total));
  report.Add("speech_per_motion_second", Median(speech) / window_seconds);
  report.Add("rvq_encode_per_motion_second", Median(encode) / window_seconds);
  report.Add("cmt_per_motion_second", Median(cmt) / window_seconds);
  report.Add("srt_per_motion_second", Median(srt) / window_seconds);
  report.Add("rvq_decode_per_motion_second", Median(decode) / window_seconds);
  report.Print(options.json);
  return absl::OkStatus();
}

}  // namespace persona::bench
