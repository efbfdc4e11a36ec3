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
  LiveAdmission admission({/*max_live_busy_share=*/0.8, /*steady_window=*/absl::Seconds(10)});
  // Nothing measured yet: admitted (only --max_sessions bounds this).
  PERSONA_EXPECT_OK(admission.Admit(0.0, kStart));
  admission.OnLiveSessions(4, kStart);
  // Not steady for a whole window yet: the new sessions' windows have not
  // all come; nothing is learnt from it.
  PERSONA_EXPECT_OK(admission.Admit(0.05, kStart + absl::Seconds(5)));
  EXPECT_EQ(admission.cost_per_session(), 0.0);
  // Four sessions steady for 10 s keep the model 60 % busy: 15 % each.
  PERSONA_EXPECT_OK(admission.Admit(0.6, kStart + absl::Seconds(11)));
  EXPECT_NEAR(admission.cost_per_session(), 0.15, 1e-9);
  admission.OnLiveSessions(5, kStart + absl::Seconds(12));  // 5 x 0.15 = 0.75 <= 0.8: it was admitted.
  const absl::Status sixth = admission.Admit(0.62, kStart + absl::Seconds(13));  // 6 x 0.15 = 0.9 > 0.8.
  EXPECT_THAT(sixth, StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("no capacity for another live stream")));
  EXPECT_THAT(sixth.message(), HasSubstr("5 live sessions"));
  EXPECT_THAT(sixth.message(), HasSubstr("80% limit"));
  // One leaves: room again.
  admission.OnLiveSessions(4, kStart + absl::Seconds(14));
  PERSONA_EXPECT_OK(admission.Admit(0.6, kStart + absl::Seconds(15)));
}

TEST(LiveAdmissionTest, ABurstIsPricedAtTheLearntCostBeforeItsLoadShows) {
  LiveAdmission admission({0.8, absl::Seconds(10)});
  admission.OnLiveSessions(2, kStart);
  PERSONA_EXPECT_OK(admission.Admit(0.4, kStart + absl::Seconds(10)));  // 20 % each.
  // Sessions open at once: each is priced at 20 % though the meter has not
  // seen them yet, so the fifth is refused (5 x 0.2 = 1.0).
  admission.OnLiveSessions(3, kStart + absl::Seconds(10));
  admission.OnLiveSessions(4, kStart + absl::Seconds(10));
  EXPECT_THAT(admission.Admit(0.4, kStart + absl::Seconds(10)), StatusIs(absl::StatusCode::kResourceExhausted));
}

TEST(LiveAdmissionTest, ZeroTurnsItOff) {
  LiveAdmission admission({0.0, absl::Seconds(1)});
  admission.OnLiveSessions(50, kStart);
  PERSONA_EXPECT_OK(admission.Admit(1.0, kStart + absl::Seconds(5)));
}

}  // namespace
}  // namespace persona::engine
