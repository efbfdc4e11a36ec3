// RunOfflineStreams against the deterministic fake model: the frames equal
// a client's stream of the same audio, concurrent streams stay apart, a
// stream longer than the session's audio buffer gets through its pauses,
// and a stream the engine refuses is an error.
#include "core/engine/offline_stream.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "absl/synchronization/notification.h"
#include "tests/testing/fake_gesture_model.h"
#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::FakeGestureModel;
using ::persona::testing::IsOk;
using ::persona::testing::StatusIs;

std::vector<float> Tone(double seconds, double hz) {
  std::vector<float> samples(static_cast<size_t>(seconds * 16000));
  for (size_t i = 0; i < samples.size(); ++i) {
    const double t = static_cast<double>(i) / 16000;
    samples[i] = static_cast<float>((0.1 + 0.1 * std::sin(2 * M_PI * 1.1 * t)) * std::sin(2 * M_PI * hz * t));
  }
  return samples;
}

class Collect : public FrameSink {
 public:
  void OnFrames(std::vector<OutputFrame> frames) override {
    absl::MutexLock lock(&mu_);
    frames_.insert(frames_.end(), frames.begin(), frames.end());
  }
  void OnFinished(const SessionSummary&) override { done_.Notify(); }
  void OnError(const absl::Status&) override { done_.Notify(); }
  std::vector<OutputFrame> Wait() {
    done_.WaitForNotification();
    absl::MutexLock lock(&mu_);
    return frames_;
  }

 private:
  absl::Mutex mu_;
  std::vector<OutputFrame> frames_ ABSL_GUARDED_BY(mu_);
  absl::Notification done_;
};

std::unique_ptr<Engine> MakeEngine(EngineOptions options = {}, FakeGestureModel::Options fake = {}) {
  auto engine = Engine::Create(std::make_unique<FakeGestureModel>(fake), options, nullptr);
  EXPECT_THAT(engine, IsOk());
  return std::move(*engine);
}

OfflineStream Stream(Engine& engine, std::vector<float> samples, const std::string& profile, uint64_t seed) {
  OfflineStream stream;
  stream.samples_16k = std::move(samples);
  stream.profile = *engine.Profile(profile);
  stream.seed = seed;
  return stream;
}

void ExpectSameFrames(const std::vector<OutputFrame>& a, const std::vector<OutputFrame>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t t = 0; t < a.size(); ++t) {
    ASSERT_EQ(a[t].index, b[t].index);
    ASSERT_EQ(a[t].poses, b[t].poses) << t;
    ASSERT_EQ(a[t].expressions, b[t].expressions) << t;
  }
}

TEST(OfflineStreamTest, FramesEqualAClientsStreamOfTheSameAudio) {
  std::unique_ptr<Engine> engine = MakeEngine();
  const std::vector<float> audio = Tone(5.0, 200);
  for (const std::string profile : {"quality", "low_latency", "live"}) {
    auto offline = RunOfflineStreams(*engine, {Stream(*engine, audio, profile, 7)});
    ASSERT_THAT(offline, IsOk());
    SessionOptions options;
    options.audio.sample_rate_hz = 16000;
    options.profile = *engine->Profile(profile);
    options.seed = 7;
    auto sink = std::make_shared<Collect>();
    auto session = engine->OpenSession(options, sink);
    ASSERT_THAT(session, IsOk());
    bool pause = false;
    ASSERT_THAT((*session)->PushSamples(audio, &pause), IsOk());
    ASSERT_THAT((*session)->EndOfAudio(), IsOk());
    ASSERT_EQ((*offline)[0].size(), 150u) << profile;
    ExpectSameFrames((*offline)[0], sink->Wait());
  }
}

TEST(OfflineStreamTest, ConcurrentStreamsKeepTheirOwnAudioAndGetThroughPauses) {
  EngineOptions options;
  options.session.max_buffered_audio_seconds = 1.0;  // 6 s streams must pause.
  FakeGestureModel::Options fake;
  fake.latency_per_call = absl::Milliseconds(5);
  std::unique_ptr<Engine> engine = MakeEngine(options, fake);
  const std::vector<float> low = Tone(6.0, 150), high = Tone(6.0, 900);
  auto frames = RunOfflineStreams(*engine, {Stream(*engine, low, "quality", 1), Stream(*engine, high, "quality", 1),
                                            Stream(*engine, low, "low_latency", 1)});
  ASSERT_THAT(frames, IsOk());
  ASSERT_EQ(frames->size(), 3u);
  for (const auto& stream : *frames) EXPECT_EQ(stream.size(), 180u);
  // The fake's expression 1 follows each frame's log-mel: the two tones differ.
  EXPECT_NE((*frames)[0][90].expressions[1], (*frames)[1][90].expressions[1]);
  auto alone = RunOfflineStreams(*engine, {Stream(*engine, high, "quality", 1)});
  ASSERT_THAT(alone, IsOk());
  ExpectSameFrames((*frames)[1], (*alone)[0]);
}

TEST(OfflineStreamTest, AStreamTheEngineRefusesIsAnError) {
  std::unique_ptr<Engine> engine = MakeEngine();
  OfflineStream stream = Stream(*engine, Tone(1.0, 200), "quality", 1);
  stream.speaker_index = 99;
  EXPECT_THAT(RunOfflineStreams(*engine, {stream}), StatusIs(absl::StatusCode::kInvalidArgument));
}

}  // namespace
}  // namespace persona::engine
