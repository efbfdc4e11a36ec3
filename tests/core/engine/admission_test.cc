#include "core/engine/admission.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

const absl::Time kStart = absl::FromUnixSeconds(1000);

TEST(LoadMeterTest, BusyShareAndRealtimeFactorPerClassOverTheWindow) {
  LoadMeter meter(absl::Seconds(10));
  for (int i = 1; i <= 10; ++i) {
    meter.AddCall(TrafficClass::kLive, kStart + absl::Seconds(i), 0.3, /*audio_seconds=*/3.0);
    meter.AddCall(TrafficClass::kBatch, kStart + absl::Seconds(i), 0.5, /*audio_seconds=*/10.0);
  }
  const absl::Time now = kStart + absl::Seconds(10);
  EXPECT_NEAR(meter.BusyShare(TrafficClass::kLive, now), 0.3, 1e-9);
  EXPECT_NEAR(meter.BusyShare(TrafficClass::kBatch, now), 0.5, 1e-9);
  EXPECT_NEAR(meter.RealtimeFactor(TrafficClass::kLive, now), 0.1, 1e-9);
  EXPECT_NEAR(meter.RealtimeFactor(TrafficClass::kBatch, now), 0.05, 1e-9);
  // Calls age out of the window: at 15 s it holds those ending at 5..10 s.
  EXPECT_NEAR(meter.BusyShare(TrafficClass::kLive, kStart + absl::Seconds(15)), 0.18, 1e-9);
  EXPECT_EQ(meter.BusyShare(TrafficClass::kLive, kStart + absl::Seconds(30)), 0.0);
  EXPECT_EQ(meter.RealtimeFactor(TrafficClass::kLive, kStart + absl::Seconds(30)), 0.0);
}

// Encoding a style reference keeps the device busy but covers no audio: it
// must not make a live stream look dearer to admission.
TEST(LoadMeterTest, OtherWorkIsBusyTimeButNotPartOfTheRealtimeFactor) {
  LoadMeter meter(absl::Seconds(10));
  meter.AddCall(TrafficClass::kLive, kStart + absl::Seconds(1), 0.3, /*audio_seconds=*/3.0);
  meter.AddOtherWork(TrafficClass::kLive, kStart + absl::Seconds(2), 0.6);
  const absl::Time now = kStart + absl::Seconds(5);
  EXPECT_NEAR(meter.BusyShare(TrafficClass::kLive, now), 0.09, 1e-9);
  EXPECT_NEAR(meter.RealtimeFactor(TrafficClass::kLive, now), 0.1, 1e-9);
}

TEST(LiveAdmissionTest, ChargesRunningSessionsTheirMeasuredLoadAndNewOnesTheirPrice) {
  LiveAdmission admission({/*max_live_busy_share=*/0.8}, absl::Seconds(10));
  // Nothing measured yet: admitted (only --max_sessions bounds this).
  PERSONA_EXPECT_OK(admission.Admit({0.0, 0.0}, kStart));
  for (int i = 0; i < 20; ++i) admission.OnOpened(kStart);
  // Twenty sessions for 20 s: the meter shows them all, 60 % busy (batching
  // makes that less than 20 x the 0.05 each costs alone). One more fits.
  const absl::Time later = kStart + absl::Seconds(20);
  PERSONA_EXPECT_OK(admission.Admit({0.6, 0.05}, later));
  EXPECT_NEAR(admission.cost_per_session(), 0.05, 1e-9);
  // Three open at once: priced at 5 % each before the meter sees them, so
  // the fourth of the burst would pass 80 % (0.62 + 4 x 0.05).
  for (int i = 0; i < 3; ++i) admission.OnOpened(later);
  const absl::Status fourth = admission.Admit({0.62, 0.05}, later);
  EXPECT_THAT(fourth, StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("no capacity for another live stream")));
  EXPECT_THAT(fourth.message(), HasSubstr("23 live sessions keep the model about 77% busy"));
  EXPECT_THAT(fourth.message(), HasSubstr("80% limit"));
  // Once the burst's load shows in the meter (here 66 %), the next fits.
  PERSONA_EXPECT_OK(admission.Admit({0.66, 0.05}, later + absl::Seconds(11)));
  // A reading of 0 (no live window in the meter's window) keeps the price.
  EXPECT_THAT(admission.Admit({0.79, 0.0}, later + absl::Seconds(12)), StatusIs(absl::StatusCode::kResourceExhausted));
}

TEST(LiveAdmissionTest, AClosedSessionNoLongerCounts) {
  LiveAdmission admission({0.8}, absl::Seconds(10));
  admission.OnOpened(kStart);
  admission.OnOpened(kStart + absl::Seconds(10));
  // The first shows in full; the second, opened just now, not at all.
  EXPECT_THAT(admission.Admit({0.5, 0.2}, kStart + absl::Seconds(10)),
              StatusIs(absl::StatusCode::kResourceExhausted));  // 0.5 + (1 + 1) x 0.2.
  admission.OnClosed(kStart + absl::Seconds(10));
  PERSONA_EXPECT_OK(admission.Admit({0.5, 0.2}, kStart + absl::Seconds(10)));  // 0.5 + 1 x 0.2.
  // Half the window later a new session's load counts half in the price.
  admission.OnOpened(kStart + absl::Seconds(10));
  PERSONA_EXPECT_OK(admission.Admit({0.4, 0.2}, kStart + absl::Seconds(15)));  // 0.4 + 0.5 x 0.2 + 0.2.
}

TEST(LiveAdmissionTest, AnIdleDeviceAlwaysTakesALiveStream) {
  // One stream once cost more than the limit (a slow device, a low limit):
  // with none open the next is still admitted, never locked out.
  LiveAdmission admission({0.3}, absl::Seconds(10));
  admission.OnOpened(kStart);
  EXPECT_THAT(admission.Admit({0.85, 0.85}, kStart + absl::Seconds(20)),
              StatusIs(absl::StatusCode::kResourceExhausted));
  admission.OnClosed(kStart);
  PERSONA_EXPECT_OK(admission.Admit({0.0, 0.0}, kStart + absl::Seconds(40)));
}

TEST(LiveAdmissionTest, ZeroTurnsItOff) {
  LiveAdmission admission({0.0}, absl::Seconds(10));
  for (int i = 0; i < 50; ++i) admission.OnOpened(kStart);
  PERSONA_EXPECT_OK(admission.Admit({1.0, 1.0}, kStart));
}

}  // namespace
}  // namespace persona::engine
