// Throughput of the audio and motion front ends (Google Benchmark).
//
//   taskset -c 0 build/bin/persona_data_bench --benchmark_repetitions=5
//       --benchmark_report_aggregates_only=true   (one line)
//
// "x_realtime" is seconds of audio (or motion) processed per CPU second on
// one thread: the real-time factor. Uses the real fixture speech where
// present, else synthetic speech-like audio. Not run by ctest.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "core/audio/audio_file.h"
#include "core/audio/features.h"
#include "core/audio/pcm_decoder.h"
#include "core/audio/resampler.h"
#include "core/data/bvh.h"
#include "core/motion/body_parts.h"
#include "core/motion/motion_clip.h"
#include "core/motion/normalizer.h"
#include "core/util/file_io.h"
#include "tests/testing/bvh_rig.h"
#include "tests/testing/fixtures.h"

namespace persona {
namespace {

constexpr double kSeconds = 60.0;

const std::vector<float>& Speech16k() {
  static const std::vector<float>* const speech = [] {
    auto* samples = new std::vector<float>();
    if (auto path = persona::testing::Beat2Fixture("2_scott_0_1_1.wav")) {
      if (auto audio = audio::LoadMono16k(*path); audio.ok()) *samples = *std::move(audio);
    }
    const size_t n = static_cast<size_t>(kSeconds * audio::kSampleRateHz);
    if (samples->size() < n) {
      std::mt19937 rng(1);
      std::uniform_real_distribution<float> noise(-0.01f, 0.01f);
      samples->resize(n);
      for (size_t i = 0; i < n; ++i) {
        const double t = static_cast<double>(i) / audio::kSampleRateHz;
        (*samples)[i] = static_cast<float>(std::max(0.0, std::sin(2 * M_PI * 3 * t)) * 0.3 *
                                           std::sin(2 * M_PI * 180 * t)) + noise(rng);
      }
    }
    samples->resize(n);
    return samples;
  }();
  return *speech;
}

void SetRealtimeCounter(benchmark::State& state, double media_seconds) {
  state.counters["x_realtime"] =
      benchmark::Counter(media_seconds * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_ComputeFeaturesOffline(benchmark::State& state) {
  const std::vector<float>& x = Speech16k();
  for (auto _ : state) {
    auto features = audio::ComputeFeatures(x);
    benchmark::DoNotOptimize(features);
  }
  SetRealtimeCounter(state, kSeconds);
}
BENCHMARK(BM_ComputeFeaturesOffline)->Unit(benchmark::kMillisecond);

// The serving path: 20 ms chunks pushed as they arrive.
void BM_StreamingFeatures20msChunks(benchmark::State& state) {
  const std::vector<float>& x = Speech16k();
  constexpr size_t kChunk = 320;
  for (auto _ : state) {
    audio::StreamingFeatureExtractor extractor;
    for (size_t i = 0; i < x.size(); i += kChunk) {
      extractor.Push(absl::MakeConstSpan(x).subspan(i, std::min(kChunk, x.size() - i)));
      extractor.DiscardFramesBefore(extractor.num_frames_ready());
      extractor.DiscardMelFramesBefore(extractor.num_mel_frames_ready());
    }
    extractor.Finish();
    benchmark::DoNotOptimize(extractor.num_frames_ready());
  }
  SetRealtimeCounter(state, kSeconds);
}
BENCHMARK(BM_StreamingFeatures20msChunks)->Unit(benchmark::kMillisecond);

void BM_DecodeAndResample48kS16(benchmark::State& state) {
  auto upsampled = audio::Resample(Speech16k(), 16000, 48000);
  std::string bytes;
  for (float v : *upsampled) {
    const int16_t s = static_cast<int16_t>(std::lround(std::clamp(v, -1.0f, 0.99996f) * 32768.0f));
    bytes.append(reinterpret_cast<const char*>(&s), 2);
  }
  constexpr size_t kChunk = 1920;  // 20 ms of 48 kHz s16.
  for (auto _ : state) {
    audio::PcmDecoder decoder(audio::PcmEncoding::kS16le, 1);
    auto resampler = audio::StreamingResampler::Create(48000, 16000);
    std::vector<float> decoded, resampled;
    for (size_t i = 0; i < bytes.size(); i += kChunk) {
      decoded.clear();
      resampled.clear();
      (void)decoder.Decode(absl::string_view(bytes).substr(i, kChunk), &decoded);
      (void)(*resampler)->Process(decoded, &resampled);
    }
    (void)(*resampler)->Flush(&resampled);
    benchmark::DoNotOptimize(resampled.data());
  }
  SetRealtimeCounter(state, kSeconds);
}
BENCHMARK(BM_DecodeAndResample48kS16)->Unit(benchmark::kMillisecond);

motion::MotionClip Motion60s() {
  const int frames = static_cast<int>(kSeconds * motion::kFrameRateHz);
  motion::MotionClip clip = motion::ZeroMotionClip(frames);
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> angle(-1.0f, 1.0f);
  for (float& v : clip.poses) v = angle(rng);
  for (size_t t = 0; t < static_cast<size_t>(frames); ++t) clip.trans[3 * t + 1] = 1.3;
  return clip;
}

void BM_MotionToNormalisedFeaturesAndBack(benchmark::State& state) {
  const motion::MotionClip clip = Motion60s();
  const motion::Normalizer normalizer = motion::Normalizer::Identity();
  for (auto _ : state) {
    motion::FeatureSequence features = motion::ClipToFeatures(clip);
    normalizer.Normalize(&features);
    normalizer.Denormalize(&features);
    motion::MotionClip back = motion::FeaturesToClip(features, motion::ClipOrigin(clip), clip.betas);
    benchmark::DoNotOptimize(back.poses.data());
  }
  SetRealtimeCounter(state, kSeconds);
}
BENCHMARK(BM_MotionToNormalisedFeaturesAndBack)->Unit(benchmark::kMillisecond);

// A BVH style reference as the server reads it: parse and retarget the
// real ZEGGS capture (68.8 s, 75 joints, 30 fps, 3.8 MB) where present,
// else 60 s of the test rig at 60 fps; x_realtime per second of motion.
void BM_BvhParseAndRetarget(benchmark::State& state) {
  std::string text;
  double seconds = 0;
  if (auto beat2 = persona::testing::Beat2FixtureDir()) {
    const std::string path = *beat2 + "/../zeggs/067_Speech_2_x_1_0.bvh";
    if (auto bytes = ReadFileToString(path); bytes.ok()) text = *std::move(bytes);
  }
  if (text.empty()) {
    text = persona::testing::MinimalRigBvh(60 * 60, true);
    seconds = 60;
  }
  for (auto _ : state) {
    auto imported = data::ReadBvhBytes(text, "reference.bvh");
    if (!imported.ok()) {
      state.SkipWithError(std::string(imported.status().message()).c_str());
      return;
    }
    seconds = imported->clip.num_frames / static_cast<double>(motion::kFrameRateHz);
    benchmark::DoNotOptimize(imported->clip.poses.data());
  }
  SetRealtimeCounter(state, seconds);
}
BENCHMARK(BM_BvhParseAndRetarget)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace persona

BENCHMARK_MAIN();
