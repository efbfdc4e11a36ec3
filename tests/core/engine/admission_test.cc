#include "core/engine/admission.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

const absl::Time kStart = absl::FromUnixSeconds(1000);

TEST(CostMeterTest, ComparesEachClassesCallsWithTheirCalibrationOverTheWindow) {
  CostMeter meter(absl::Seconds(10));
  for (int i = 1; i <= 10; ++i) {
    meter.AddCall(TrafficClass::kLive, kStart + absl::Seconds(i), 0.03, /*expected_seconds=*/0.02);
    meter.AddCall(TrafficClass::kBatch, kStart + absl::Seconds(i), 0.5, 0.5);
    meter.AddCall(TrafficClass::kLive, kStart + absl::Seconds(i), 9.0, /*not calibrated=*/0.0);
  }
  const absl::Time now = kStart + absl::Seconds(10);
  EXPECT_NEAR(meter.CostRatio(TrafficClass::kLive, now), 1.5, 1e-9) << "uncalibrated calls do not count";
  EXPECT_NEAR(meter.CostRatio(TrafficClass::kBatch, now), 1.0, 1e-9);
  // Calls age out of the window: at 15 s it holds those ending at 5..10 s,
  // too few to tell.
  EXPECT_EQ(meter.CostRatio(TrafficClass::kLive, kStart + absl::Seconds(15)), 0.0);
  EXPECT_NEAR(meter.CostRatio(TrafficClass::kLive, kStart + absl::Seconds(15), /*min_calls=*/6), 1.5, 1e-9);
  EXPECT_EQ(meter.CostRatio(TrafficClass::kLive, kStart + absl::Seconds(30), 1), 0.0);
}

TEST(LiveAdmissionTest, AdmitsWhileTheOpenStreamsSharesAndTheNewOnesFit) {
  LiveAdmission admission({/*max_live_busy_share=*/0.8});
  // Live-profile streams at 6 % each (their windows' cost in full batches,
  // where one alone costs 15 %): thirteen fit, the fourteenth would pass 80 %.
  for (int i = 0; i < 13; ++i) {
    PERSONA_ASSERT_OK(admission.Admit(0.06, /*cost_ratio=*/0.0)) << "stream " << i;
    admission.OnOpened(0.06);
  }
  const absl::Status refused = admission.Admit(0.06, 0.0);
  EXPECT_THAT(refused, StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("no capacity for another live stream")));
  EXPECT_THAT(refused.message(), HasSubstr("13 live streams need about 78% of the model's throughput"));
  EXPECT_THAT(refused.message(), HasSubstr("one more (6.0%)"));
  EXPECT_THAT(refused.message(), HasSubstr("80% limit"));
  // A cheaper stream still fits; a closed one frees its share.
  PERSONA_EXPECT_OK(admission.Admit(0.015, 0.0));
  admission.OnClosed(0.06);
  PERSONA_EXPECT_OK(admission.Admit(0.06, 0.0));
  EXPECT_EQ(admission.open_streams(), 12);
  EXPECT_NEAR(admission.open_share(), 0.72, 1e-9);
}

TEST(LiveAdmissionTest, CallsRunningSlowerOrFasterThanCalibratedScaleEveryPrice) {
  LiveAdmission admission({0.8});
  for (int i = 0; i < 10; ++i) admission.OnOpened(0.06);
  PERSONA_EXPECT_OK(admission.Admit(0.06, 1.0));  // 0.66.
  EXPECT_THAT(admission.Admit(0.06, 1.25), StatusIs(absl::StatusCode::kResourceExhausted,
                                                   HasSubstr("10 live streams need about 75%")));  // 0.825.
  for (int i = 0; i < 3; ++i) admission.OnOpened(0.06);
  EXPECT_THAT(admission.Admit(0.06, 0.0), StatusIs(absl::StatusCode::kResourceExhausted)) << "0.84, unknown: 1";
  PERSONA_EXPECT_OK(admission.Admit(0.06, 0.9)) << "0.756: the start measured the calls slower than they run";
}

TEST(LiveAdmissionTest, AnIdleDeviceAlwaysTakesALiveStream) {
  // A stream dearer than the limit (a slow device, a low limit) is still
  // admitted alone, never locked out; a second is not.
  LiveAdmission admission({0.3});
  PERSONA_EXPECT_OK(admission.Admit(0.85, 2.0));
  admission.OnOpened(0.85);
  EXPECT_THAT(admission.Admit(0.01, 0.0), StatusIs(absl::StatusCode::kResourceExhausted));
  admission.OnClosed(0.85);
  EXPECT_EQ(admission.open_share(), 0.0);
  PERSONA_EXPECT_OK(admission.Admit(0.85, 2.0));
}

TEST(LiveAdmissionTest, ZeroTurnsItOff) {
  LiveAdmission admission({0.0});
  for (int i = 0; i < 50; ++i) admission.OnOpened(0.5);
  PERSONA_EXPECT_OK(admission.Admit(0.5, 3.0));
}

}  // namespace
}  // namespace persona::engine
