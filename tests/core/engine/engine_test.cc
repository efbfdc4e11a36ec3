// The streaming engine against the deterministic fake model: frame
// accounting, alignment, locked prefixes, batching, bounded memory,
// cancellation, backpressure, fairness, silence and bad input.
#include "core/engine/engine.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <random>
#include <thread>

#include "absl/cleanup/cleanup.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "core/audio/features.h"
#include "core/engine/inference_worker.h"
#include "core/motion/motion_clip.h"
#include "tests/core/engine/session_test_peer.h"
#include "tests/testing/fake_gesture_model.h"
#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::FakeGestureModel;
using ::persona::testing::StatusIs;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

// Collects everything a session delivers.
class RecordingSink : public FrameSink {
 public:
  void OnFrames(std::vector<OutputFrame> frames) override {
    absl::MutexLock lock(&mu_);
    EXPECT_FALSE(done_.HasBeenNotified()) << "frames after the end";
    for (auto& frame : frames) frames_.push_back(frame);
  }
  void OnFinished(const SessionSummary& summary) override {
    absl::MutexLock lock(&mu_);
    summary_ = summary;
    finished_ = true;
    done_.Notify();
  }
  void OnError(const absl::Status& status) override {
    absl::MutexLock lock(&mu_);
    error_ = status;
    done_.Notify();
  }
  void OnAudioCapacity() override {
    absl::MutexLock lock(&mu_);
    ++capacity_calls_;
  }

  bool WaitDone(absl::Duration timeout = absl::Seconds(60)) { return done_.WaitForNotificationWithTimeout(timeout); }
  int capacity_calls() const {
    absl::MutexLock lock(&mu_);
    return capacity_calls_;
  }
  std::vector<OutputFrame> frames() const {
    absl::MutexLock lock(&mu_);
    return frames_;
  }
  size_t frame_count() const {
    absl::MutexLock lock(&mu_);
    return frames_.size();
  }
  bool finished() const {
    absl::MutexLock lock(&mu_);
    return finished_;
  }
  absl::Status error() const {
    absl::MutexLock lock(&mu_);
    return error_;
  }
  SessionSummary summary() const {
    absl::MutexLock lock(&mu_);
    return summary_;
  }

 private:
  mutable absl::Mutex mu_;
  std::vector<OutputFrame> frames_;
  SessionSummary summary_;
  bool finished_ = false;
  absl::Status error_;
  int capacity_calls_ = 0;
  absl::Notification done_;
};

// Speech-like test audio: a tone whose loudness changes every frame-ish.
std::vector<float> TestAudio(double seconds, int sample_rate_hz = 16000, float min_amplitude = 0.05f) {
  const int64_t n = std::llround(seconds * sample_rate_hz);
  std::vector<float> samples(n);
  for (int64_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / sample_rate_hz;
    const float envelope = min_amplitude + 0.25f * static_cast<float>(0.5 + 0.5 * std::sin(2 * M_PI * 1.3 * t));
    samples[i] = envelope * static_cast<float>(std::sin(2 * M_PI * 220 * t));
  }
  return samples;
}

std::string AsF32Bytes(const std::vector<float>& samples) {
  return std::string(reinterpret_cast<const char*>(samples.data()), samples.size() * sizeof(float));
}

FakeGestureModel::Options Slow(absl::Duration latency) {
  FakeGestureModel::Options options;
  options.latency_per_call = latency;
  return options;
}

struct EngineHarness {
  explicit EngineHarness(FakeGestureModel::Options fake = {}, EngineOptions options = {}) {
    auto model = std::make_unique<FakeGestureModel>(fake);
    log = model->log();
    auto created = Engine::Create(std::move(model), options, nullptr);
    EXPECT_TRUE(created.ok()) << created.status();
    engine = std::move(*created);
  }
  SessionOptions Options(const std::string& profile = "quality") {
    SessionOptions options;
    options.audio.sample_rate_hz = 16000;
    options.audio.encoding = audio::PcmEncoding::kF32le;
    options.profile = *engine->Profile(profile);
    options.seed = 42;
    return options;
  }
  std::shared_ptr<FakeGestureModel::Log> log;
  std::unique_ptr<Engine> engine;
};

// Lets a FakeGestureModel's style encodings finish (once).
void OpenGate(absl::Notification& gate) {
  if (!gate.HasBeenNotified()) gate.Notify();
}

// Streams `bytes` in random chunk sizes (odd splits included) and ends.
void StreamInChunks(Session& session, const std::string& bytes, std::mt19937& rng, size_t max_chunk = 9000) {
  std::uniform_int_distribution<size_t> size(1, max_chunk);
  for (size_t offset = 0; offset < bytes.size();) {
    const size_t n = std::min(size(rng), bytes.size() - offset);
    bool pause = false;
    ASSERT_THAT(session.PushAudio(absl::string_view(bytes).substr(offset, n), &pause), persona::testing::IsOk());
    offset += n;
  }
  ASSERT_THAT(session.EndOfAudio(), persona::testing::IsOk());
}

TEST(EngineTest, EveryThirtiethOfASecondYieldsExactlyOneFrame) {
  EngineOptions options;
  options.session.max_buffered_audio_seconds = 1e9;
  EngineHarness harness({}, options);
  std::mt19937 rng(3);
  for (const std::string profile : {"quality", "low_latency", "live"}) {
    for (double seconds : {0.02, 0.1, 1.0, 4.2, 128 / 30.0, 4.3, 7.5, 10.0, 13.37}) {
      auto sink = std::make_shared<RecordingSink>();
      auto session = harness.engine->OpenSession(harness.Options(profile), sink);
      ASSERT_TRUE(session.ok()) << session.status();
      StreamInChunks(**session, AsF32Bytes(TestAudio(seconds)), rng);
      ASSERT_TRUE(sink->WaitDone()) << profile << " " << seconds;
      ASSERT_TRUE(sink->finished()) << sink->error();
      const auto frames = sink->frames();
      const int64_t expected = std::llround(30 * seconds);
      ASSERT_EQ(static_cast<int64_t>(frames.size()), expected) << profile << " " << seconds << " s";
      for (int64_t i = 0; i < expected; ++i) {
        ASSERT_EQ(frames[i].index, i) << "gap or repeat";
        EXPECT_NEAR(frames[i].time_code_seconds, std::ceil(1600.0 * i / 3) / 16000, 1e-12);
      }
      EXPECT_EQ(sink->summary().frames, expected);
      EXPECT_NEAR(sink->summary().audio_seconds, seconds, 1e-4);
      EXPECT_TRUE(sink->summary().style_resembled_speakers.empty()) << "no reference, no resemblance";
    }
  }
  EXPECT_EQ(harness.engine->active_sessions(), 0);
}

TEST(EngineTest, EachFrameComesFromItsOwnAudio) {
  EngineHarness harness;
  const std::vector<float> audio = TestAudio(12.3);
  auto offline = audio::ComputeFeatures(audio);
  ASSERT_TRUE(offline.ok());
  for (const std::string profile : {"quality", "low_latency", "live"}) {
    auto sink = std::make_shared<RecordingSink>();
    auto session = harness.engine->OpenSession(harness.Options(profile), sink);
    ASSERT_TRUE(session.ok());
    std::mt19937 rng(11);
    StreamInChunks(**session, AsF32Bytes(audio), rng);
    ASSERT_TRUE(sink->WaitDone());
    const auto frames = sink->frames();
    ASSERT_EQ(static_cast<int64_t>(frames.size()), offline->num_frames);
    for (int64_t t = 0; t < offline->num_frames; ++t) {
      ASSERT_NEAR(frames[t].expressions[0], FakeGestureModel::kRmsGain * offline->Frame(t)[audio::kRmsFeature], 2e-5)
          << profile << " frame " << t;
    }
  }
}

TEST(EngineTest, WindowsLockThePreviousWindowsLastContentAndStyleTokens) {
  EngineHarness harness;
  for (const std::string profile : {"quality", "low_latency", "live"}) {
    {
      absl::MutexLock lock(&harness.log->mu);
      harness.log->calls.clear();
    }
    auto sink = std::make_shared<RecordingSink>();
    auto options = harness.Options(profile);
    const WindowPlan plan = options.profile.plan;
    auto session = harness.engine->OpenSession(options, sink);
    ASSERT_TRUE(session.ok());
    std::mt19937 rng(5);
    StreamInChunks(**session, AsF32Bytes(TestAudio(9.0)), rng);
    ASSERT_TRUE(sink->WaitDone());
    absl::MutexLock lock(&harness.log->mu);
    std::vector<model::WindowRequest> windows;
    for (const auto& call : harness.log->calls) {
      for (const auto& request : call.requests) windows.push_back(request);
    }
    ASSERT_EQ(static_cast<int64_t>(windows.size()), plan.WindowCount(270)) << profile;
    EXPECT_TRUE(windows[0].locked_tokens[0].empty()) << "window 0 decodes every token";
    // Recompute what the fake returned for window k - 1 and check window k
    // locked exactly its tokens [hop_tokens, hop_tokens + locked).
    FakeGestureModel reference;
    for (size_t k = 1; k < windows.size(); ++k) {
      auto previous = reference.GenerateWindows({windows[k - 1]}, nullptr);
      ASSERT_TRUE(previous.ok());
      for (int part = 0; part < motion::kNumBodyParts; ++part) {
        const auto& tokens = (*previous)[0].content_tokens[part];
        std::vector<int32_t> expected(tokens.begin() + plan.hop_tokens(),
                                      tokens.begin() + plan.hop_tokens() + plan.locked_prefix_tokens());
        ASSERT_EQ(windows[k].locked_tokens[part], expected) << profile << " window " << k << " part " << part;
        // The prefix's style tokens travel with it (rows of style layers).
        const auto& style = (*previous)[0].style_tokens[part];
        const size_t layers = style.size() / tokens.size();
        if (part == motion::kNumBodyParts - 1) {
          EXPECT_TRUE(windows[k].locked_style_tokens[part].empty());
          continue;
        }
        ASSERT_GT(layers, 0u);
        std::vector<int32_t> expected_style(style.begin() + plan.hop_tokens() * layers,
                                            style.begin() + (plan.hop_tokens() + plan.locked_prefix_tokens()) * layers);
        ASSERT_EQ(windows[k].locked_style_tokens[part], expected_style) << profile << " window " << k << " part " << part;
      }
      EXPECT_NE(windows[k].seed, windows[k - 1].seed);
    }
  }
}

TEST(EngineTest, WindowsPastTheEndOfTheAudioArePaddedWithTheStreamsOwnSilence) {
  EngineHarness harness;
  auto sink = std::make_shared<RecordingSink>();
  auto options = harness.Options("quality");
  auto session = harness.engine->OpenSession(options, sink);
  ASSERT_TRUE(session.ok());
  std::mt19937 rng(6);
  const std::vector<float> audio = TestAudio(5.0);  // 150 frames: the second window reaches past them.
  StreamInChunks(**session, AsF32Bytes(audio), rng);
  ASSERT_TRUE(sink->WaitDone());
  // What the stream's own extractor gives digital silence at its end.
  audio::StreamingFeatureExtractor extractor;
  extractor.Push(audio);
  extractor.Finish();
  const std::vector<float> floor = extractor.SilenceFeaturesAt(149);
  EXPECT_GT(floor[0], -1.0f) << "a loud stream's floor lies far above digital silence's -1.5";
  absl::MutexLock lock(&harness.log->mu);
  const model::WindowRequest* last = nullptr;
  for (const auto& call : harness.log->calls) {
    for (const auto& request : call.requests) last = &request;
  }
  ASSERT_NE(last, nullptr);
  const int64_t start = options.profile.plan.WindowStart(1);
  ASSERT_GT(start + 128, 150) << "the last window must reach past the audio";
  for (int64_t t = 150; t < start + 128; ++t) {
    const float* row = last->audio_features.data() + (t - start) * audio::kFrameFeatureDims;
    for (int d = 0; d < audio::kFrameFeatureDims; ++d) ASSERT_EQ(row[d], floor[d]) << "frame " << t << " dim " << d;
  }
}

// Runs `sessions` streams concurrently and returns each one's frames.
std::vector<std::vector<OutputFrame>> RunConcurrent(int sessions, int max_batch) {
  EngineOptions options;
  options.worker.max_batch_size = max_batch;
  options.worker.max_queue_delay = absl::Milliseconds(20);
  EngineHarness harness(Slow(absl::Milliseconds(2)), options);
  std::vector<std::shared_ptr<RecordingSink>> sinks;
  std::vector<std::shared_ptr<Session>> open;  // The RPC layer holds its sessions.
  std::vector<std::thread> threads;
  for (int s = 0; s < sessions; ++s) {
    auto sink = std::make_shared<RecordingSink>();
    sinks.push_back(sink);
    auto session_options = harness.Options(s % 2 == 0 ? "quality" : "low_latency");
    session_options.seed = 100 + s;
    auto session = harness.engine->OpenSession(session_options, sink);
    EXPECT_TRUE(session.ok());
    open.push_back(*session);
    threads.emplace_back([session = *session, s] {
      std::mt19937 rng(s);
      StreamInChunks(*session, AsF32Bytes(TestAudio(6.0 + s * 0.37)), rng, 3000);
    });
  }
  for (auto& thread : threads) thread.join();
  std::vector<std::vector<OutputFrame>> frames;
  for (auto& sink : sinks) {
    EXPECT_TRUE(sink->WaitDone());
    frames.push_back(sink->frames());
  }
  return frames;
}

TEST(EngineTest, BatchedSessionsGetTheSameFramesAsUnbatched) {
  const auto batched = RunConcurrent(8, 8);
  const auto unbatched = RunConcurrent(8, 1);
  ASSERT_EQ(batched.size(), unbatched.size());
  for (size_t s = 0; s < batched.size(); ++s) {
    ASSERT_EQ(batched[s].size(), unbatched[s].size()) << "session " << s;
    for (size_t t = 0; t < batched[s].size(); ++t) {
      ASSERT_EQ(batched[s][t].poses, unbatched[s][t].poses) << "session " << s << " frame " << t;
      ASSERT_EQ(batched[s][t].expressions, unbatched[s][t].expressions);
    }
  }
}

TEST(EngineTest, ConcurrentWindowsAreBatchedTogether) {
  EngineOptions options;
  options.worker.max_batch_size = 8;
  options.worker.max_queue_delay = absl::Milliseconds(50);
  EngineHarness harness(Slow(absl::Milliseconds(20)), options);
  std::vector<std::shared_ptr<RecordingSink>> sinks;
  std::vector<std::shared_ptr<Session>> sessions;
  for (int s = 0; s < 6; ++s) {
    sinks.push_back(std::make_shared<RecordingSink>());
    sessions.push_back(*harness.engine->OpenSession(harness.Options(), sinks.back()));
  }
  const std::string audio = AsF32Bytes(TestAudio(4.3));
  for (auto& session : sessions) {
    bool pause = false;
    ASSERT_TRUE(session->PushAudio(audio, &pause).ok());
  }
  for (auto& session : sessions) ASSERT_TRUE(session->EndOfAudio().ok());
  for (auto& sink : sinks) ASSERT_TRUE(sink->WaitDone());
  absl::MutexLock lock(&harness.log->mu);
  size_t largest = 0;
  for (const auto& call : harness.log->calls) largest = std::max(largest, call.requests.size());
  EXPECT_GE(largest, 4u) << "windows ready together should share a model call";
}

TEST(EngineTest, MemoryIsBoundedWhateverTheStreamLength) {
  FakeGestureModel::Options fake;
  fake.record_calls = false;
  EngineHarness harness(fake);
  auto sink = std::make_shared<RecordingSink>();
  auto session = *harness.engine->OpenSession(harness.Options(), sink);
  const std::string minute = AsF32Bytes(TestAudio(60.0));
  size_t after_one_minute = 0, largest_later = 0;
  for (int m = 0; m < 10; ++m) {
    for (size_t offset = 0; offset < minute.size(); offset += 32000) {
      bool pause = false;
      ASSERT_TRUE(session->PushAudio(absl::string_view(minute).substr(offset, 32000), &pause).ok());
      // Stay at most 8 s ahead of the model, as a paced client does, so the
      // backlog (and what it holds) does not depend on this machine's speed.
      while (SessionTestPeer::ReceivedAudioSeconds(*session) - sink->frame_count() / 30.0 > 8) {
        absl::SleepFor(absl::Milliseconds(1));
      }
    }
    if (m == 0) after_one_minute = SessionTestPeer::RetainedBytes(*session);
    if (m > 0) largest_later = std::max(largest_later, SessionTestPeer::RetainedBytes(*session));
  }
  ASSERT_TRUE(session->EndOfAudio().ok());
  ASSERT_TRUE(sink->WaitDone());
  EXPECT_EQ(sink->frame_count(), 10u * 60 * 30);
  EXPECT_GT(after_one_minute, 0u);
  // Retained bytes count buffer capacity, which grows in doublings with the
  // largest backlog seen, and that depends on scheduling: one doubling is not
  // growth. A buffer that kept the stream would hold ten times as much.
  EXPECT_LE(largest_later, after_one_minute * 2) << "memory grew with the stream";
}

TEST(EngineTest, CancellingMidWindowFreesTheSessionAndSparesOthers) {
  EngineHarness harness(Slow(absl::Milliseconds(100)));
  auto victim_sink = std::make_shared<RecordingSink>();
  auto other_sink = std::make_shared<RecordingSink>();
  auto victim = *harness.engine->OpenSession(harness.Options(), victim_sink);
  auto other = *harness.engine->OpenSession(harness.Options(), other_sink);
  EXPECT_EQ(harness.engine->active_sessions(), 2);
  bool pause = false;
  ASSERT_TRUE(victim->PushAudio(AsF32Bytes(TestAudio(20.0)), &pause).ok());
  ASSERT_TRUE(other->PushAudio(AsF32Bytes(TestAudio(5.0)), &pause).ok());
  absl::SleepFor(absl::Milliseconds(30));  // A window of each is in the model.
  victim->Cancel();
  EXPECT_EQ(harness.engine->active_sessions(), 1) << "the slot is free at once";
  EXPECT_THAT(victim->PushAudio("abcd", &pause), StatusIs(absl::StatusCode::kFailedPrecondition));
  ASSERT_TRUE(other->EndOfAudio().ok());
  ASSERT_TRUE(other_sink->WaitDone());
  EXPECT_TRUE(other_sink->finished());
  EXPECT_EQ(other_sink->frame_count(), 150u);
  absl::SleepFor(absl::Milliseconds(250));
  EXPECT_FALSE(victim_sink->WaitDone(absl::ZeroDuration())) << "no call after cancel";
  EXPECT_EQ(harness.engine->queue_depth(), 0);
}

TEST(EngineTest, AWindowTheModelRefusesFailsOnlyItsOwnSession) {
  EngineOptions options;
  options.worker.max_batch_size = 4;
  options.worker.max_queue_delay = absl::Milliseconds(200);
  FakeGestureModel::Options fake;
  fake.refused_speaker_index = 1;
  EngineHarness harness(fake, options);
  auto good_sink = std::make_shared<RecordingSink>();
  auto bad_sink = std::make_shared<RecordingSink>();
  SessionOptions bad_options = harness.Options();
  bad_options.speaker_index = 1;
  auto good = *harness.engine->OpenSession(harness.Options(), good_sink);
  auto bad = *harness.engine->OpenSession(bad_options, bad_sink);
  const std::string audio = AsF32Bytes(TestAudio(5.0));
  for (auto* session : {good.get(), bad.get()}) {
    bool pause = false;
    ASSERT_TRUE(session->PushAudio(audio, &pause).ok());
    ASSERT_TRUE(session->EndOfAudio().ok());
  }
  ASSERT_TRUE(good_sink->WaitDone());
  ASSERT_TRUE(bad_sink->WaitDone());
  EXPECT_TRUE(good_sink->finished()) << good_sink->error();
  EXPECT_EQ(good_sink->frame_count(), 150u);
  EXPECT_THAT(bad_sink->error(), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("speaker index 1 refused")));
  absl::MutexLock lock(&harness.log->mu);
  size_t largest = 0;
  for (const auto& call : harness.log->calls) largest = std::max(largest, call.requests.size());
  EXPECT_GE(largest, 2u) << "the two sessions' windows should have shared a call";
}

// A session has one job waiting at a time (its style, then one window), so
// a queue bound of max_sessions holds every session at once: even with every
// session's style encoding held up and audio for many windows sent, no
// running session is failed by a full queue.
TEST(EngineTest, AQueueAsLargeAsTheSessionLimitNeverFailsARunningSession) {
  EngineOptions options;
  options.max_sessions = 3;
  options.worker.max_queued_jobs = 3;
  options.worker.max_batch_size = 1;
  absl::Notification style_gate;
  FakeGestureModel::Options fake = Slow(absl::Milliseconds(20));
  fake.style_gate = &style_gate;
  EngineHarness harness(fake, options);
  absl::Cleanup open_gate = [&] { OpenGate(style_gate); };  // Before the worker joins, whatever fails.
  std::vector<std::shared_ptr<RecordingSink>> sinks;
  std::vector<std::shared_ptr<Session>> sessions;
  const std::string audio = AsF32Bytes(TestAudio(8.0));
  for (int s = 0; s < 3; ++s) {
    SessionOptions session_options = harness.Options();
    if (s < 2) session_options.style_references = {{motion::ZeroMotionClip(60)}};
    sinks.push_back(std::make_shared<RecordingSink>());
    sessions.push_back(*harness.engine->OpenSession(session_options, sinks.back()));
    bool pause = false;
    ASSERT_TRUE(sessions.back()->PushAudio(audio, &pause).ok()) << "session " << s;
    ASSERT_TRUE(sessions.back()->EndOfAudio().ok()) << "session " << s;
  }
  OpenGate(style_gate);
  for (int s = 0; s < 3; ++s) {
    ASSERT_TRUE(sinks[s]->WaitDone(absl::Seconds(30))) << "session " << s;
    EXPECT_TRUE(sinks[s]->finished()) << "session " << s << ": " << sinks[s]->error();
    EXPECT_EQ(sinks[s]->frame_count(), 240u) << "session " << s;
  }
  EXPECT_LE(harness.engine->queue_depth(), 3);
}

// A bound below the session limit could fail running sessions: refused.
TEST(EngineTest, AQueueBoundBelowTheSessionLimitIsRefused) {
  EngineOptions options;
  options.max_sessions = 4;
  options.worker.max_queued_jobs = 3;
  EXPECT_THAT(Engine::Create(std::make_unique<FakeGestureModel>(), options, nullptr),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("max_queued_jobs (3) must be at least max_sessions (4)")));
}

TEST(EngineTest, AudioPausesWhileTheStyleIsStillBeingEncoded) {
  absl::Notification style_gate;
  FakeGestureModel::Options fake;
  fake.style_gate = &style_gate;
  EngineHarness harness(fake);
  absl::Cleanup open_gate = [&] { OpenGate(style_gate); };
  SessionOptions options = harness.Options();
  options.style_references = {{motion::ZeroMotionClip(60)}};
  auto sink = std::make_shared<RecordingSink>();
  auto session = *harness.engine->OpenSession(options, sink);
  // 35 s at once, past max_buffered_audio_seconds (30), before any window
  // can run: the client must be told to wait, not allowed to buffer hours.
  bool pause = false;
  ASSERT_TRUE(session->PushAudio(AsF32Bytes(TestAudio(35.0)), &pause).ok());
  EXPECT_TRUE(pause);
  OpenGate(style_gate);
  ASSERT_TRUE(session->EndOfAudio().ok());
  ASSERT_TRUE(sink->WaitDone());
  EXPECT_TRUE(sink->finished()) << sink->error();
  EXPECT_EQ(sink->frame_count(), 1050u);
  EXPECT_GE(sink->capacity_calls(), 1) << "the pause was lifted";
}

// Sessions held by their RPCs outlive the Engine: once it is gone they
// refuse work with an error, and letting go of them (here from many threads
// at once, one mid-window) touches nothing freed.
TEST(EngineTest, SessionsOutliveTheirEngineSafely) {
  auto harness = std::make_unique<EngineHarness>(Slow(absl::Milliseconds(50)));
  std::vector<std::shared_ptr<Session>> sessions;
  std::vector<std::shared_ptr<RecordingSink>> sinks;
  for (int s = 0; s < 4; ++s) {
    SessionOptions options = harness->Options();
    if (s == 0) options.style_references = {{motion::ZeroMotionClip(60)}};
    sinks.push_back(std::make_shared<RecordingSink>());
    sessions.push_back(*harness->engine->OpenSession(options, sinks.back()));
    bool pause = false;
    ASSERT_TRUE(sessions.back()->PushAudio(AsF32Bytes(TestAudio(5.0)), &pause).ok());
  }
  harness.reset();  // Mid-window for some of them.
  for (int s = 0; s < 4; ++s) {
    bool pause = false;
    EXPECT_THAT(sessions[s]->PushAudio(AsF32Bytes(TestAudio(0.1)), &pause),
                StatusIs(absl::StatusCode::kFailedPrecondition))
        << "session " << s;
  }
  std::vector<std::thread> releasers;
  for (auto& session : sessions) {
    releasers.emplace_back([held = std::move(session)]() mutable {
      held->Cancel();
      held.reset();
    });
  }
  for (std::thread& t : releasers) t.join();
}

TEST(EngineTest, DroppingTheLastReferenceFreesTheSlot) {
  EngineHarness harness;
  {
    auto session = *harness.engine->OpenSession(harness.Options(), std::make_shared<RecordingSink>());
    bool pause = false;
    ASSERT_TRUE(session->PushAudio(AsF32Bytes(TestAudio(1.0)), &pause).ok());
    EXPECT_EQ(harness.engine->active_sessions(), 1);
  }
  EXPECT_EQ(harness.engine->active_sessions(), 0);
}

// The worker's own bound (what the Engine sizes to its session limit).
TEST(InferenceWorkerTest, AFullQueueRefusesWorkWithResourceExhausted) {
  WorkerOptions options;
  options.max_queued_jobs = 1;
  options.max_batch_size = 1;
  absl::Notification style_gate;
  FakeGestureModel::Options fake;
  fake.style_gate = &style_gate;
  InferenceWorker worker(std::make_unique<FakeGestureModel>(fake), options, nullptr);
  absl::Cleanup open_gate = [&] { OpenGate(style_gate); };
  std::atomic<int> done{0};
  auto count = [&](auto) { ++done; };
  const std::vector<model::StyleReference> references = {{motion::ZeroMotionClip(60)}};
  // Taken by the worker, held at the gate; the second waits; the third is
  // over the bound.
  ASSERT_TRUE(worker.SubmitStyle(1, TrafficClass::kLive, references, count).ok());
  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (worker.queue_depth() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(1));
  ASSERT_TRUE(worker.SubmitStyle(2, TrafficClass::kLive, references, count).ok());
  EXPECT_THAT(worker.SubmitStyle(3, TrafficClass::kLive, references, count),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("queue full")));
  EXPECT_EQ(worker.queue_depth(), 1) << "the queue never grows past its bound";
  OpenGate(style_gate);
  while (done < 2 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(1));
  EXPECT_EQ(done, 2);
}

// A long style reference is encoded a slice per turn: the windows of a
// session queued behind it are served after its first slice, not after the
// whole clip.
TEST(InferenceWorkerTest, ALongStyleReferenceIsEncodedBetweenOtherSessionsWindows) {
  WorkerOptions options;
  options.style_slice_frames = 100;
  options.max_queue_delay = absl::ZeroDuration();
  absl::Notification style_gate;
  FakeGestureModel::Options fake;
  fake.style_gate = &style_gate;
  auto model = std::make_unique<FakeGestureModel>(fake);
  const std::shared_ptr<FakeGestureModel::Log> log = model->log();
  InferenceWorker worker(std::move(model), options, nullptr);
  absl::Cleanup open_gate = [&] { OpenGate(style_gate); };
  // A short reference holds the worker at the gate while the rest queues.
  ASSERT_TRUE(worker.SubmitStyle(99, TrafficClass::kLive, {{motion::ZeroMotionClip(60)}}, [](auto) {}).ok());
  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (worker.queue_depth() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(1));
  absl::Mutex mu;
  std::vector<int> slices_before_window;
  int slices_before_style_done = -1;
  ASSERT_TRUE(worker
                  .SubmitStyle(1, TrafficClass::kLive, {{motion::ZeroMotionClip(450)}},
                               [&](absl::StatusOr<std::shared_ptr<const model::StyleCondition>> style) {
                                 EXPECT_TRUE(style.ok()) << style.status();
                                 absl::MutexLock lock(&mu), log_lock(&log->mu);
                                 slices_before_style_done = log->style_slices;
                               })
                  .ok());
  const model::ModelConfig config = FakeGestureModel().config();
  model::WindowRequest request;
  request.audio_features.assign(static_cast<size_t>(config.window_frames) * audio::kFrameFeatureDims, 0.0f);
  ASSERT_TRUE(worker
                  .SubmitWindow(2, TrafficClass::kLive, request,
                                [&](absl::StatusOr<model::WindowResult> result, const JobStats&) {
                                  EXPECT_TRUE(result.ok());
                                  absl::MutexLock lock(&mu), log_lock(&log->mu);
                                  slices_before_window.push_back(log->style_slices);
                                })
                  .ok());
  OpenGate(style_gate);
  while (absl::Now() < deadline) {
    {
      absl::MutexLock lock(&mu);
      if (slices_before_style_done >= 0 && !slices_before_window.empty()) break;
    }
    absl::SleepFor(absl::Milliseconds(1));
  }
  absl::MutexLock lock(&mu);
  // One slice for the short clip, then the long one's first of 5.
  EXPECT_THAT(slices_before_window, ElementsAre(2));
  EXPECT_EQ(slices_before_style_done, 1 + 5);
}

// A window for CallsServing: its owner, traffic class and decoding steps.
struct QueuedWindow {
  uint64_t owner;
  TrafficClass traffic;
  int steps = 18;
};

// Windows queued behind a busy worker, submitted in the order given: which
// calls serve them (owners per call, in call order).
std::vector<std::vector<uint64_t>> CallsServing(const WorkerOptions& options, const std::vector<QueuedWindow>& windows) {
  absl::Notification style_gate;
  FakeGestureModel::Options fake;
  fake.style_gate = &style_gate;
  InferenceWorker worker(std::make_unique<FakeGestureModel>(fake), options, nullptr);
  absl::Cleanup open_gate = [&] { OpenGate(style_gate); };
  absl::Mutex mu;
  // Built from the callbacks, which run per call in order (a live call
  // served between a batch call's steps calls back before it).
  std::vector<std::vector<uint64_t>> calls;
  std::vector<int> call_sizes;
  int done = 0;
  const std::vector<model::StyleReference> references = {{motion::ZeroMotionClip(60)}};
  // Holds the worker at the gate.
  EXPECT_TRUE(worker.SubmitStyle(99, TrafficClass::kLive, references, [](auto) {}).ok());
  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (worker.queue_depth() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(1));
  const model::ModelConfig config = FakeGestureModel().config();
  for (const auto& [owner, traffic, steps] : windows) {
    model::WindowRequest request;
    request.audio_features.assign(static_cast<size_t>(config.window_frames) * audio::kFrameFeatureDims, 0.0f);
    request.decoding.steps = steps;
    EXPECT_TRUE(worker
                    .SubmitWindow(owner, traffic, std::move(request),
                                  [&, owner = owner](absl::StatusOr<model::WindowResult>, const JobStats& stats) {
                                    absl::MutexLock lock(&mu);
                                    // A call's windows call back one after another.
                                    if (calls.empty() || static_cast<int>(calls.back().size()) >= call_sizes.back() ||
                                        call_sizes.back() != stats.batch_size) {
                                      calls.emplace_back();
                                      call_sizes.push_back(stats.batch_size);
                                    }
                                    calls.back().push_back(owner);
                                    ++done;
                                  })
                    .ok());
  }
  OpenGate(style_gate);
  while (absl::Now() < deadline) {
    {
      absl::MutexLock lock(&mu);
      if (done >= static_cast<int>(windows.size())) break;
    }
    absl::SleepFor(absl::Milliseconds(1));
  }
  absl::MutexLock lock(&mu);
  return calls;
}

TEST(InferenceWorkerTest, WindowsShareACallByStepCountSoShortOnesNeverWaitForLongOnes) {
  WorkerOptions options;
  options.max_batch_size = 8;
  options.max_queue_delay = absl::ZeroDuration();
  // Quality (18 steps) and low-latency (4) windows queued together: the
  // low-latency ones are not held for the quality ones' steps.
  const auto calls = CallsServing(options, {{1, TrafficClass::kLive, 18},
                                            {2, TrafficClass::kLive, 4},
                                            {3, TrafficClass::kLive, 18},
                                            {4, TrafficClass::kLive, 4}});
  EXPECT_THAT(calls, ElementsAre(ElementsAre(1, 3), ElementsAre(2, 4)));
}

TEST(InferenceWorkerTest, LiveWindowsAreServedBeforeBatchWindowsAndNeverShareACall) {
  WorkerOptions options;
  options.max_batch_size = 2;
  options.max_queue_delay = absl::ZeroDuration();
  const auto calls = CallsServing(options, {{1, TrafficClass::kBatch},
                                            {2, TrafficClass::kBatch},
                                            {3, TrafficClass::kBatch},
                                            {4, TrafficClass::kLive},
                                            {5, TrafficClass::kBatch},
                                            {6, TrafficClass::kLive}});
  // The live windows first, together; then the batch ones in arrival order,
  // one per call while live streams run (a live window arriving meanwhile
  // waits for one batch window, not a batch of them).
  EXPECT_THAT(calls, ElementsAre(ElementsAre(4, 6), ElementsAre(1), ElementsAre(2), ElementsAre(3), ElementsAre(5)));
}

// A live window that arrives while a long batch window is in the model is
// served between that window's decoding steps, not after it.
TEST(InferenceWorkerTest, ALiveWindowArrivingDuringABatchCallIsServedBetweenItsSteps) {
  FakeGestureModel::Options fake;
  fake.latency_per_step = absl::Milliseconds(20);  // 18 steps: 0.36 s a batch window.
  WorkerOptions options;
  options.max_queue_delay = absl::ZeroDuration();
  InferenceWorker worker(std::make_unique<FakeGestureModel>(fake), options, nullptr);
  const model::ModelConfig config = FakeGestureModel().config();
  auto request = [&](int steps) {
    model::WindowRequest r;
    r.audio_features.assign(static_cast<size_t>(config.window_frames) * audio::kFrameFeatureDims, 0.0f);
    r.decoding.steps = steps;
    return r;
  };
  absl::Mutex mu;
  std::vector<std::string> finished;
  absl::Notification batch_done, live_done;
  JobStats live_stats;
  ASSERT_TRUE(worker
                  .SubmitWindow(1, TrafficClass::kBatch, request(18),
                                [&](absl::StatusOr<model::WindowResult> result, const JobStats&) {
                                  EXPECT_TRUE(result.ok());
                                  absl::MutexLock lock(&mu);
                                  finished.push_back("batch");
                                  batch_done.Notify();
                                })
                  .ok());
  // Once the batch window is in the model (the queue is empty again).
  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (worker.queue_depth() > 0 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(1));
  ASSERT_TRUE(worker
                  .SubmitWindow(2, TrafficClass::kLive, request(1),
                                [&](absl::StatusOr<model::WindowResult> result, const JobStats& stats) {
                                  EXPECT_TRUE(result.ok());
                                  absl::MutexLock lock(&mu);
                                  finished.push_back("live");
                                  live_stats = stats;
                                  live_done.Notify();
                                })
                  .ok());
  ASSERT_TRUE(batch_done.WaitForNotificationWithTimeout(absl::Seconds(30)));
  ASSERT_TRUE(live_done.WaitForNotificationWithTimeout(absl::Seconds(30)));
  absl::MutexLock lock(&mu);
  EXPECT_THAT(finished, ElementsAre("live", "batch"));
  EXPECT_EQ(live_stats.batch_size, 1);
}

TEST(InferenceWorkerTest, WithoutLiveStreamsBatchWindowsShareCalls) {
  WorkerOptions options;
  options.max_batch_size = 2;
  options.max_queue_delay = absl::ZeroDuration();
  const auto calls =
      CallsServing(options, {{1, TrafficClass::kBatch}, {2, TrafficClass::kBatch}, {3, TrafficClass::kBatch}});
  EXPECT_THAT(calls, ElementsAre(ElementsAre(1, 2), ElementsAre(3)));
}

TEST(InferenceWorkerTest, ABatchWindowPastItsWaitIsServedInTurn) {
  WorkerOptions options;
  options.max_batch_size = 2;
  options.max_queue_delay = absl::ZeroDuration();
  options.max_batch_wait = absl::ZeroDuration();  // Every batch window is "old": arrival order again.
  options.max_batch_size_beside_live = 2;
  const auto calls =
      CallsServing(options, {{1, TrafficClass::kBatch}, {2, TrafficClass::kLive}, {3, TrafficClass::kBatch}});
  // The old batch windows go first, in one call; the live window is served
  // between that call's steps, so it calls back first.
  EXPECT_THAT(calls, ElementsAre(ElementsAre(2), ElementsAre(1, 3)));
}

TEST(EngineTest, SessionLimitAndDrainingRefuseNewSessions) {
  EngineOptions options;
  options.max_sessions = 2;
  EngineHarness harness({}, options);
  auto a = harness.engine->OpenSession(harness.Options(), std::make_shared<RecordingSink>());
  auto b = harness.engine->OpenSession(harness.Options(), std::make_shared<RecordingSink>());
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_THAT(harness.engine->OpenSession(harness.Options(), std::make_shared<RecordingSink>()),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("session limit")));
  (*a)->Cancel();
  EXPECT_TRUE(harness.engine->OpenSession(harness.Options(), std::make_shared<RecordingSink>()).ok());
  harness.engine->StopAcceptingSessions();
  (*b)->Cancel();
  EXPECT_THAT(harness.engine->OpenSession(harness.Options(), std::make_shared<RecordingSink>()),
              StatusIs(absl::StatusCode::kUnavailable));
}

// Admission prices each live stream at its share of the device, measured
// when the engine starts (a slow fake: one call costs about 40 ms whatever
// its size, so a 1 s budget would find batching gains; 0.12 s measures one
// batch size and prices windows without them).
TEST(EngineTest, LiveStreamsAreAdmittedByTheirProfilesMeasuredShareOfTheDevice) {
  FakeGestureModel::Options slow;
  slow.latency_per_call = absl::Milliseconds(40);
  EngineOptions options;
  options.admission.max_live_busy_share = 0.8;
  options.admission.calibration_budget_per_profile = absl::Milliseconds(120);
  EngineHarness harness(slow, options);
  Engine& engine = *harness.engine;
  ASSERT_NE(engine.window_costs(), nullptr);
  const double live_share = engine.LiveStreamShare(engine.Profile(ProfileKind::kLive));
  const double quality_share = engine.LiveStreamShare(engine.Profile(ProfileKind::kQuality));
  ASSERT_GT(quality_share, 0);
  EXPECT_GT(live_share, 10 * quality_share) << "24 windows a quality hop where the live profile runs one";
  // Live-profile streams until one is refused: as many as fit in 80 %.
  std::vector<std::shared_ptr<Session>> open;
  auto open_until_refused = [&](const std::string& profile) {
    for (int n = 0;; ++n) {
      auto session = engine.OpenSession(harness.Options(profile), std::make_shared<RecordingSink>());
      if (!session.ok()) {
        EXPECT_THAT(session.status(), StatusIs(absl::StatusCode::kResourceExhausted,
                                               HasSubstr("no capacity for another live stream")));
        return n;
      }
      open.push_back(*session);
      if (open.size() >= 60) return n;
    }
  };
  const int live = open_until_refused("live");
  EXPECT_EQ(live, std::max(1, static_cast<int>(0.8 / live_share + 1e-9)));
  // Readiness still says yes: a quality stream (the cheapest) fits.
  PERSONA_EXPECT_OK(engine.LiveCapacity());
  const int quality = open_until_refused("quality");
  EXPECT_EQ(quality, static_cast<int>((0.8 - live * live_share) / quality_share + 1e-9));
  EXPECT_THAT(engine.LiveCapacity(), StatusIs(absl::StatusCode::kResourceExhausted));
  // Batch work yields to live streams, so it is not priced.
  SessionOptions batch = harness.Options();
  batch.traffic = TrafficClass::kBatch;
  EXPECT_TRUE(engine.OpenSession(batch, std::make_shared<RecordingSink>()).ok());
  // A closed stream gives its share back.
  open.front()->Cancel();
  PERSONA_EXPECT_OK(engine.LiveCapacity());
  EXPECT_TRUE(engine.OpenSession(harness.Options("live"), std::make_shared<RecordingSink>()).ok());
}

TEST(EngineTest, NoSessionStarvesUnderLoad) {
  EngineOptions options;
  options.worker.max_batch_size = 2;
  options.worker.max_queue_delay = absl::ZeroDuration();
  EngineHarness harness(Slow(absl::Milliseconds(5)), options);
  std::vector<std::shared_ptr<RecordingSink>> sinks;
  std::vector<std::shared_ptr<Session>> sessions;
  const std::string audio = AsF32Bytes(TestAudio(20.0));
  for (int s = 0; s < 8; ++s) {
    sinks.push_back(std::make_shared<RecordingSink>());
    sessions.push_back(*harness.engine->OpenSession(harness.Options("low_latency"), sinks.back()));
    bool pause = false;
    ASSERT_TRUE(sessions.back()->PushAudio(audio, &pause).ok());
  }
  // 8 sessions x 38 windows through batches of 2: after a while every session
  // must have made progress, not only the first ones.
  absl::SleepFor(absl::Milliseconds(400));
  for (int s = 0; s < 8; ++s) EXPECT_GT(sinks[s]->frame_count(), 0u) << "session " << s << " starved";
  for (auto& session : sessions) ASSERT_TRUE(session->EndOfAudio().ok());
  for (auto& sink : sinks) ASSERT_TRUE(sink->WaitDone());
}

// ... and the speakers it resembles reach the session's summary.
TEST(EngineTest, StyleReferenceIsEncodedOncePerSession) {
  FakeGestureModel::Options fake;
  fake.style_resembles = {0.25f, 0.75f};
  EngineHarness harness(fake);
  auto options = harness.Options();
  options.style_references = {{motion::ZeroMotionClip(60)}};
  auto sink = std::make_shared<RecordingSink>();
  auto session = *harness.engine->OpenSession(options, sink);
  std::mt19937 rng(1);
  StreamInChunks(*session, AsF32Bytes(TestAudio(15.0)), rng);
  ASSERT_TRUE(sink->WaitDone());
  EXPECT_EQ(sink->summary().style_resembled_speakers, (std::vector<float>{0.25f, 0.75f}));
  absl::MutexLock lock(&harness.log->mu);
  EXPECT_EQ(harness.log->style_encodings, 1);
  size_t windows = 0;
  for (const auto& call : harness.log->calls) {
    for (const auto& request : call.requests) {
      EXPECT_NE(request.style, nullptr);
      ++windows;
    }
  }
  EXPECT_GE(windows, 4u);
}

// The worker keeps encodings by content: sessions sharing a reference clip
// cost one encoding; another clip, or the same clip driving other parts, its
// own; the cache is bounded.
TEST(EngineTest, AReferenceSharedBySessionsIsEncodedOnce) {
  WorkerOptions worker;
  worker.style_cache_entries = 2;
  EngineOptions options;
  options.worker = worker;
  EngineHarness harness({}, options);
  motion::MotionClip calm = motion::ZeroMotionClip(60), other = motion::ZeroMotionClip(60);
  other.poses[10] = 0.5f;
  motion::MotionClip third = motion::ZeroMotionClip(64);
  model::StyledParts upper_only{};
  upper_only[0] = true;
  auto run = [&](std::vector<model::StyleReference> references) {
    SessionOptions session_options = harness.Options();
    session_options.style_references = std::move(references);
    auto sink = std::make_shared<RecordingSink>();
    auto session = *harness.engine->OpenSession(session_options, sink);
    std::mt19937 rng(1);
    StreamInChunks(*session, AsF32Bytes(TestAudio(1.0)), rng);
    EXPECT_TRUE(sink->WaitDone());
    EXPECT_TRUE(sink->finished()) << sink->error();
    absl::MutexLock lock(&harness.log->mu);
    return harness.log->style_encodings;
  };
  EXPECT_EQ(run({{calm}}), 1);
  EXPECT_EQ(run({{calm}}), 1) << "the same clip again: from the cache";
  EXPECT_EQ(run({{other}}), 2) << "one pose value differs: another clip";
  EXPECT_EQ(run({{calm, upper_only}}), 3) << "the same clip driving other parts";
  EXPECT_EQ(run({{third}}), 4);
  EXPECT_EQ(run({{calm}}), 5) << "evicted: the cache holds the last 2";
}

TEST(EngineTest, InLongSilenceTheAvatarSettlesTowardsItsRestPoseWithoutFreezingAndComesBack) {
  FakeGestureModel::Options fake;
  fake.jitter = 0.05f;
  EngineHarness harness(fake);
  std::vector<float> audio = TestAudio(6.0);
  audio.resize(audio.size() + 16000 * 6, 0.0f);  // Then six seconds of silence ...
  const std::vector<float> more = TestAudio(3.0);
  audio.insert(audio.end(), more.begin(), more.end());  // ... and speech again.
  auto sink = std::make_shared<RecordingSink>();
  auto session = *harness.engine->OpenSession(harness.Options(), sink);
  std::mt19937 rng(2);
  StreamInChunks(*session, AsF32Bytes(audio), rng);
  ASSERT_TRUE(sink->WaitDone());
  const auto frames = sink->frames();
  ASSERT_EQ(frames.size(), 450u);
  // Mean absolute frame-to-frame change of the upper body, and its mean
  // distance from the rest pose (the fake's: every rotation zero).
  auto speed = [&](int from, int to) {
    double total = 0;
    for (int t = from + 1; t < to; ++t) {
      for (int d = 9; d < 66; ++d) total += std::abs(frames[t].poses[d] - frames[t - 1].poses[d]);
    }
    return total / (to - from - 1);
  };
  auto offset = [&](int from, int to) {
    double total = 0;
    for (int t = from; t < to; ++t) {
      for (int d = 9; d < 66; ++d) total += std::abs(frames[t].poses[d]);
    }
    return total / (to - from);
  };
  const double speaking = speed(30, 170), settled = speed(240, 360), again = speed(375, 450);
  EXPECT_LT(settled, speaking * 0.3) << "the avatar keeps moving in silence";
  EXPECT_GT(settled, 0.0) << "the avatar froze";
  EXPECT_GT(again, speaking * 0.7) << "the avatar did not come back with the speech";
  EXPECT_LT(offset(240, 360), 0.3 * offset(30, 170)) << "the avatar did not settle towards its rest pose";
}

TEST(EngineTest, BadAudioGetsPreciseErrors) {
  EngineHarness harness;
  {
    auto session = *harness.engine->OpenSession(harness.Options(), std::make_shared<RecordingSink>());
    const float nan = std::nanf("");
    bool pause = false;
    EXPECT_THAT(session->PushAudio(std::string(reinterpret_cast<const char*>(&nan), 4), &pause),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("nan")));
  }
  {
    auto options = harness.Options();
    options.audio.encoding = audio::PcmEncoding::kS16le;
    auto session = *harness.engine->OpenSession(options, std::make_shared<RecordingSink>());
    bool pause = false;
    ASSERT_TRUE(session->PushAudio("abc", &pause).ok()) << "odd splits are fine mid-stream";
    EXPECT_THAT(session->EndOfAudio(), StatusIs(absl::StatusCode::kInvalidArgument));
  }
  {
    auto sink = std::make_shared<RecordingSink>();
    auto session = *harness.engine->OpenSession(harness.Options(), sink);
    ASSERT_TRUE(session->EndOfAudio().ok());
    bool pause = false;
    EXPECT_THAT(session->PushAudio("abcd", &pause), StatusIs(absl::StatusCode::kFailedPrecondition));
    ASSERT_TRUE(sink->WaitDone());
    EXPECT_EQ(sink->frame_count(), 0u);
  }
  auto options = harness.Options();
  options.audio.sample_rate_hz = 96000;
  EXPECT_THAT(harness.engine->OpenSession(options, std::make_shared<RecordingSink>()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("audio.sample_rate_hz 96000")));
  EXPECT_EQ(harness.engine->active_sessions(), 0);
}

TEST(EngineTest, ResamplesOtherRatesToTheSameFrameCount) {
  EngineHarness harness;
  for (int rate : {8000, 22050, 44100, 48000}) {
    auto options = harness.Options();
    options.audio.sample_rate_hz = rate;
    auto sink = std::make_shared<RecordingSink>();
    auto session = *harness.engine->OpenSession(options, sink);
    std::mt19937 rng(rate);
    StreamInChunks(*session, AsF32Bytes(TestAudio(5.5, rate)), rng);
    ASSERT_TRUE(sink->WaitDone());
    EXPECT_EQ(sink->frame_count(), 165u) << rate;
  }
}

// Records frames and checkpoints, with how many frames came before each.
class CheckpointSink : public RecordingSink {
 public:
  void OnFrames(std::vector<OutputFrame> frames) override {
    {
      absl::MutexLock lock(&checkpoint_mu_);
      delivered_ += static_cast<int64_t>(frames.size());
    }
    RecordingSink::OnFrames(std::move(frames));
  }
  void OnCheckpoint(const SessionCheckpoint& checkpoint) override {
    absl::MutexLock lock(&checkpoint_mu_);
    checkpoints_.push_back({checkpoint, delivered_});
  }
  std::vector<std::pair<SessionCheckpoint, int64_t>> checkpoints() const {
    absl::MutexLock lock(&checkpoint_mu_);
    return checkpoints_;
  }

 private:
  mutable absl::Mutex checkpoint_mu_;
  int64_t delivered_ = 0;
  std::vector<std::pair<SessionCheckpoint, int64_t>> checkpoints_;
};

// The windows the fake model was asked for since the log was last taken.
std::vector<model::WindowRequest> TakeRequests(FakeGestureModel::Log& log) {
  absl::MutexLock lock(&log.mu);
  std::vector<model::WindowRequest> requests;
  for (const auto& call : log.calls) requests.insert(requests.end(), call.requests.begin(), call.requests.end());
  log.calls.clear();
  return requests;
}

// Pushes `samples` (mono float32) from sample `first` on, in chunks, and ends.
void StreamFrom(Session& session, const std::vector<float>& samples, int64_t first, std::mt19937& rng) {
  const std::vector<float> rest(samples.begin() + first, samples.end());
  StreamInChunks(session, AsF32Bytes(rest), rng);
}

TEST(EngineTest, AStreamResumedFromACheckpointContinuesWithTheFramesItWouldHaveHad) {
  // Windows that disagree where they meet, so the resumed overlap-add and
  // the live profile's handover offset have something to continue.
  FakeGestureModel::Options fake;
  fake.window_bias = 0.05f;
  EngineHarness harness(fake);
  for (const std::string profile : {"quality", "low_latency", "live"}) {
    for (int rate : {16000, 48000}) {
      SCOPED_TRACE(profile + " at " + std::to_string(rate) + " Hz");
      // Pauses long enough for the avatar to settle (the post-processing's
      // filters then carry state across the checkpoints).
      std::vector<float> audio = TestAudio(11.0, rate);
      for (auto [from, to] : {std::pair{2.5, 4.0}, std::pair{6.0, 7.0}}) {
        std::fill(audio.begin() + static_cast<int64_t>(from * rate), audio.begin() + static_cast<int64_t>(to * rate),
                  0.0f);
      }
      const int64_t total_frames = 330;
      auto options = harness.Options(profile);
      options.audio.sample_rate_hz = rate;
      options.checkpoints = true;
      auto original_sink = std::make_shared<CheckpointSink>();
      TakeRequests(*harness.log);
      auto original = *harness.engine->OpenSession(options, original_sink);
      std::mt19937 rng(rate);
      StreamFrom(*original, audio, 0, rng);
      ASSERT_TRUE(original_sink->WaitDone());
      const std::vector<model::WindowRequest> original_windows = TakeRequests(*harness.log);
      ASSERT_TRUE(original_sink->finished()) << original_sink->error();
      const std::vector<OutputFrame> frames = original_sink->frames();
      ASSERT_EQ(static_cast<int64_t>(frames.size()), total_frames);
      const auto checkpoints = original_sink->checkpoints();
      ASSERT_GE(checkpoints.size(), 2u);
      for (const auto& [checkpoint, delivered_before] : checkpoints) {
        // Each comes right after the frames it says were delivered.
        EXPECT_EQ(checkpoint.next_frame, delivered_before);
        EXPECT_EQ(checkpoint.seed, options.seed);
      }

      for (size_t pick : {size_t{0}, checkpoints.size() / 2, checkpoints.size() - 1}) {
        const SessionCheckpoint& checkpoint = checkpoints[pick].first;
        SCOPED_TRACE("resumed after window " + std::to_string(checkpoint.replay_window));
        auto resumed_options = options;
        resumed_options.resume = checkpoint;
        auto resumed_sink = std::make_shared<CheckpointSink>();
        auto resumed = harness.engine->OpenSession(resumed_options, resumed_sink);
        ASSERT_TRUE(resumed.ok()) << resumed.status();
        const int64_t replay_from = ReplayInputSample(checkpoint, rate);
        ASSERT_LE(replay_from, static_cast<int64_t>(audio.size()));
        StreamFrom(**resumed, audio, replay_from, rng);
        ASSERT_TRUE(resumed_sink->WaitDone());
        ASSERT_TRUE(resumed_sink->finished()) << resumed_sink->error();
        // The model saw the checkpoint's window again with every token
        // locked, then exactly the windows the original stream went on with.
        const std::vector<model::WindowRequest> windows = TakeRequests(*harness.log);
        const size_t j = static_cast<size_t>(checkpoint.replay_window);
        ASSERT_EQ(windows.size(), original_windows.size() - j);
        EXPECT_EQ(windows[0].locked_tokens, checkpoint.content_tokens);
        EXPECT_EQ(windows[0].locked_style_tokens, checkpoint.style_tokens);
        for (size_t i = 0; i < windows.size(); ++i) {
          EXPECT_EQ(windows[i].audio_features, original_windows[j + i].audio_features) << "window " << j + i;
          if (i == 0) continue;
          EXPECT_EQ(windows[i].seed, original_windows[j + i].seed);
          EXPECT_EQ(windows[i].locked_tokens, original_windows[j + i].locked_tokens) << "window " << j + i;
          EXPECT_EQ(windows[i].locked_style_tokens, original_windows[j + i].locked_style_tokens);
        }
        const std::vector<OutputFrame> continued = resumed_sink->frames();
        // Nothing lost, nothing repeated: the frames from the checkpoint on.
        ASSERT_EQ(static_cast<int64_t>(continued.size()), total_frames - checkpoint.next_frame);
        EXPECT_EQ(resumed_sink->summary().frames, total_frames);
        double largest_difference = 0;
        for (size_t i = 0; i < continued.size(); ++i) {
          const OutputFrame& expected = frames[checkpoint.next_frame + i];
          ASSERT_EQ(continued[i].index, expected.index);
          EXPECT_EQ(continued[i].time_code_seconds, expected.time_code_seconds);
          for (size_t d = 0; d < expected.poses.size(); ++d) {
            largest_difference = std::max<double>(largest_difference, std::abs(continued[i].poses[d] - expected.poses[d]));
          }
          for (size_t d = 0; d < expected.expressions.size(); ++d) {
            largest_difference =
                std::max<double>(largest_difference, std::abs(continued[i].expressions[d] - expected.expressions[d]));
          }
          for (size_t d = 0; d < expected.transl.size(); ++d) {
            largest_difference = std::max<double>(largest_difference, std::abs(continued[i].transl[d] - expected.transl[d]));
          }
        }
        // At 16 kHz the features of the re-sent audio are the original's bit
        // for bit; at other rates the resampler restarts a little earlier.
        EXPECT_LE(largest_difference, rate == 16000 ? 0.0 : 1e-3);
      }
    }
  }
}

TEST(EngineTest, ACheckpointOfAnotherStreamShapeIsRefused) {
  EngineHarness harness;
  auto options = harness.Options("quality");
  options.checkpoints = true;
  auto sink = std::make_shared<CheckpointSink>();
  auto session = *harness.engine->OpenSession(options, sink);
  std::mt19937 rng(3);
  StreamFrom(*session, TestAudio(8.0), 0, rng);
  ASSERT_TRUE(sink->WaitDone());
  ASSERT_FALSE(sink->checkpoints().empty());
  const SessionCheckpoint good = sink->checkpoints().front().first;

  auto refused = [&](SessionOptions resumed) {
    return harness.engine->OpenSession(std::move(resumed), std::make_shared<RecordingSink>()).status();
  };
  SessionOptions other_profile = harness.Options("low_latency");
  other_profile.resume = good;
  EXPECT_THAT(refused(other_profile), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("does not follow window")));
  SessionOptions other_seed = options;
  other_seed.seed = 7;
  other_seed.resume = good;
  EXPECT_THAT(refused(other_seed), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("seed")));
  SessionOptions short_tokens = options;
  short_tokens.resume = good;
  short_tokens.resume->content_tokens[1].pop_back();
  EXPECT_THAT(refused(short_tokens), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("part 1")));
  SessionOptions bad_token = options;
  bad_token.resume = good;
  bad_token.resume->style_tokens[0][0] = -3;
  EXPECT_THAT(refused(bad_token), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("token -3")));
}

}  // namespace
}  // namespace persona::engine
