#include "core/engine/admission.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testing/status_matchers.h"

namespace persona::engine {
namespace {

using ::persona::testing::StatusIs;
using ::testing::HasSubstr;

const absl::Time kStart = absl::FromUnixSeconds(1000);

TEST(LoadMeterTest, BusyShareIsModelTimePerClassOverTheWindow) {
  LoadMeter meter(absl::Seconds(10));
  for (int i = 1; i <= 10; ++i) {
    meter.AddCall(TrafficClass::kLive, kStart + absl::Seconds(i), 0.3);
    meter.AddCall(TrafficClass::kBatch, kStart + absl::Seconds(i), 0.5);
  }
  EXPECT_NEAR(meter.BusyShare(TrafficClass::kLive, kStart + absl::Seconds(10)), 0.3, 1e-9);
  EXPECT_NEAR(meter.BusyShare(TrafficClass::kBatch, kStart + absl::Seconds(10)), 0.5, 1e-9);
  // Calls age out of the window: at 15 s it holds those ending at 5..10 s.
  EXPECT_NEAR(meter.BusyShare(TrafficClass::kLive, kStart + absl::Seconds(15)), 0.18, 1e-9);
  EXPECT_EQ(meter.BusyShare(TrafficClass::kLive, kStart + absl::Seconds(30)), 0.0);
}

TEST(LiveAdmissionTest, AdmitsUntilTheLearntCostOfOneMoreSessionPassesTheLimit) {
  LiveAdmission admission({/*max_live_busy_share=*/0.8}, absl::Seconds(10));
  // Nothing measured yet: admitted (only --max_sessions bounds this).
  PERSONA_EXPECT_OK(admission.Admit(0.0, kStart));
  for (int i = 0; i < 4; ++i) admission.OnOpened(kStart);
  // No session has been open for a whole window: nothing is learnt yet.
  PERSONA_EXPECT_OK(admission.Admit(0.05, kStart + absl::Seconds(5)));
  EXPECT_EQ(admission.cost_per_session(), 0.0);
  // Four sessions open for 10 s keep the model 60 % busy: 15 % each.
  PERSONA_EXPECT_OK(admission.Admit(0.6, kStart + absl::Seconds(10)));
  EXPECT_NEAR(admission.cost_per_session(), 0.15, 1e-9);
  admission.OnOpened(kStart + absl::Seconds(10));  // 5 x 0.15 = 0.75 <= 0.8: it was admitted.
  // The new one is priced before its load shows: 6 x 0.15 = 0.9 > 0.8.
  const absl::Status sixth = admission.Admit(0.6, kStart + absl::Seconds(11));
  EXPECT_THAT(sixth, StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("no capacity for another live stream")));
  EXPECT_THAT(sixth.message(), HasSubstr("5 live sessions"));
  EXPECT_THAT(sixth.message(), HasSubstr("80% limit"));
  // One leaves: room again once its load has left the meter's window (the
  // remaining four at 15 % each) and the readings have shown it.
  admission.OnClosed(kStart);
  for (int t = 21; t < 26; ++t) admission.Admit(0.6, kStart + absl::Seconds(t)).IgnoreError();
  PERSONA_EXPECT_OK(admission.Admit(0.6, kStart + absl::Seconds(26)));
}

TEST(LiveAdmissionTest, TheCostFollowsTheLoadAsSessionsBatchBetter) {
  LiveAdmission admission({0.8}, absl::Seconds(10));
  for (int i = 0; i < 10; ++i) admission.OnOpened(kStart);
  PERSONA_EXPECT_OK(admission.Admit(0.5, kStart + absl::Seconds(10)));  // 5 % each.
  // Batching makes each cheaper as the load grows: the readings bring the
  // cost down, and with it more sessions fit than the first reading said.
  for (int reading = 0; reading < 10; ++reading) {
    PERSONA_EXPECT_OK(admission.Admit(0.3, kStart + absl::Seconds(11 + reading)));
  }
  EXPECT_NEAR(admission.cost_per_session(), 0.03, 1e-3);
}

TEST(LiveAdmissionTest, ZeroTurnsItOff) {
  LiveAdmission admission({0.0}, absl::Seconds(1));
  for (int i = 0; i < 50; ++i) admission.OnOpened(kStart);
  PERSONA_EXPECT_OK(admission.Admit(1.0, kStart + absl::Seconds(5)));
}

}  // namespace
}  // namespace persona::engine
