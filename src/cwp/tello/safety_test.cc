#include "cwp/tello/safety.h"

#include <gtest/gtest.h>

#include <cmath>

#include "cwp/core/error.h"

namespace cwp {
namespace {

// Fresh inputs at time t: state, video and an output all just produced, 80% battery,
// inside the fence.
SafetyInputs Fresh(double t, Eigen::Vector3d v = Eigen::Vector3d(-0.1, 0.05, 0)) {
  SafetyInputs in;
  in.t_s = t;
  in.command_W = v;
  in.command_time_s = t;
  in.state_time_s = t;
  in.video_time_s = t;
  in.battery_pct = 80;
  in.position_W = Eigen::Vector3d(1.5, 0, 1.5);
  return in;
}

SafetyMonitor Monitor(SafetyOptions o = {}) {
  return SafetyMonitor(o, RcMapping{}, Eigen::Vector3d(1.5, 0, 1.5));
}

TEST(Safety, FreshInputsFly) {
  SafetyMonitor m = Monitor();
  const SafetyDecision d = m.Decide(Fresh(1.0));
  EXPECT_EQ(d.action, SafetyAction::kFly);
  EXPECT_EQ(d.reason, "ok");
  // Heading pi: -x_W is forward (b), +y_W is right (a).
  EXPECT_EQ(d.rc.v, (std::array<int, 4>{5, 10, 0, 0}));
}

TEST(Safety, SpeedLimitClipsTheNormAndBoundsRc) {
  SafetyMonitor m = Monitor();
  const SafetyDecision d = m.Decide(Fresh(1.0, Eigen::Vector3d(-2.0, 0, 0)));
  EXPECT_EQ(d.action, SafetyAction::kFly);
  EXPECT_EQ(d.reason, "speed limited");
  EXPECT_NEAR(d.v_W.norm(), 0.5, 1e-12);
  EXPECT_EQ(d.rc.v[1], 50);
  EXPECT_EQ(m.mapping().rc_limit, 50);
}

TEST(Safety, WatchdogHoversOnStaleOrMissingOutput) {
  SafetyMonitor m = Monitor();
  SafetyInputs in = Fresh(2.0);
  in.command_time_s = 1.6;  // 0.4 s old > 0.3 s
  SafetyDecision d = m.Decide(in);
  EXPECT_EQ(d.action, SafetyAction::kHover);
  EXPECT_TRUE(d.rc.IsZero());
  EXPECT_NE(d.reason.find("watchdog"), std::string::npos) << d.reason;
  in = Fresh(2.1);
  in.command_W.reset();
  EXPECT_EQ(m.Decide(in).action, SafetyAction::kHover);
  // Recovery: fresh output flies again.
  EXPECT_EQ(m.Decide(Fresh(2.2)).action, SafetyAction::kFly);
}

TEST(Safety, BadOutputAndOutOfDistributionImagesHover) {
  SafetyMonitor m = Monitor();
  EXPECT_EQ(m.Decide(Fresh(1.0, Eigen::Vector3d(NAN, 0, 0))).action, SafetyAction::kHover);
  EXPECT_EQ(m.Decide(Fresh(1.1, Eigen::Vector3d(0, 4.0, 0))).action, SafetyAction::kHover);
  SafetyInputs in = Fresh(1.2);
  in.ood_score = 1.4;  // within the default threshold 1.5
  EXPECT_EQ(m.Decide(in).action, SafetyAction::kFly);
  in.ood_score = 2.0;
  const SafetyDecision d = m.Decide(in);
  EXPECT_EQ(d.action, SafetyAction::kHover);
  EXPECT_NE(d.reason.find("out of distribution"), std::string::npos);
}

TEST(Safety, LostStateOrVideoHoversThenLands) {
  SafetyMonitor m = Monitor();
  SafetyInputs in = Fresh(10.0);
  in.video_time_s = 9.4;  // 0.6 s > lost_hover_s 0.5
  EXPECT_EQ(m.Decide(in).action, SafetyAction::kHover);
  in.t_s = 11.5;  // 2.1 s > lost_land_s 2.0
  in.command_time_s = in.state_time_s = 11.5;
  const SafetyDecision d = m.Decide(in);
  EXPECT_EQ(d.action, SafetyAction::kLand);
  EXPECT_NE(d.reason.find("video"), std::string::npos);
  // Latched: fresh inputs do not undo a landing.
  EXPECT_EQ(m.Decide(Fresh(12.0)).action, SafetyAction::kLand);
  SafetyMonitor s = Monitor();
  in = Fresh(5.0);
  in.state_time_s = 2.0;
  EXPECT_EQ(s.Decide(in).action, SafetyAction::kLand);
}

TEST(Safety, LowBatteryLands) {
  SafetyMonitor m = Monitor();
  SafetyInputs in = Fresh(1.0);
  in.battery_pct = 19;
  const SafetyDecision d = m.Decide(in);
  EXPECT_EQ(d.action, SafetyAction::kLand);
  EXPECT_EQ(d.reason, "battery 19% below 20%");
}

TEST(Safety, GeofenceRemovesOutwardMotionThenLands) {
  SafetyMonitor m = Monitor();  // half sizes (1, 1.5, 0.8), margin 0.3 around (1.5, 0, 1.5)
  SafetyInputs in = Fresh(1.0, Eigen::Vector3d(0.2, -0.1, 0.1));
  in.position_W = Eigen::Vector3d(2.6, 0, 1.5);  // 0.1 m beyond +x
  SafetyDecision d = m.Decide(in);
  EXPECT_EQ(d.action, SafetyAction::kFly);
  EXPECT_EQ(d.v_W, Eigen::Vector3d(0, -0.1, 0.1));
  EXPECT_EQ(d.reason, "geofence: outward command removed");
  in.command_W = Eigen::Vector3d(-0.2, 0, 0);  // inward is allowed
  EXPECT_EQ(m.Decide(in).v_W, Eigen::Vector3d(-0.2, 0, 0));
  in.position_W = Eigen::Vector3d(1.5, 0, 0.3);  // 0.4 m below the box
  d = m.Decide(in);
  EXPECT_EQ(d.action, SafetyAction::kLand);
  EXPECT_NE(d.reason.find("geofence"), std::string::npos);
}

TEST(Safety, OperatorAbortLandsAndASecondOneStopsTheMotors) {
  SafetyMonitor m = Monitor();
  SafetyInputs in = Fresh(1.0);
  in.aborts = 1;
  EXPECT_EQ(m.Decide(in).action, SafetyAction::kLand);
  in.aborts = 2;
  EXPECT_EQ(m.Decide(in).action, SafetyAction::kEmergency);
  in.aborts = 0;
  EXPECT_EQ(m.Decide(in).action, SafetyAction::kEmergency) << "latched";
  ASSERT_EQ(m.events().size(), 2u);
  EXPECT_EQ(m.events()[0].reason, "operator abort");
  EXPECT_EQ(m.events()[1].reason, "second operator abort");
}

TEST(Safety, LongHoverLands) {
  SafetyMonitor m = Monitor();
  SafetyInputs in = Fresh(0);
  in.ood_score = 9;
  for (double t = 0; t <= 5.0; t += 0.1) {
    in.t_s = in.command_time_s = in.state_time_s = in.video_time_s = t;
    ASSERT_EQ(m.Decide(in).action, SafetyAction::kHover) << t;
  }
  in.t_s = in.command_time_s = in.state_time_s = in.video_time_s = 5.2;
  const SafetyDecision d = m.Decide(in);
  EXPECT_EQ(d.action, SafetyAction::kLand);
  EXPECT_NE(d.reason.find("hovering for 5.2 s"), std::string::npos) << d.reason;
}

TEST(Safety, EventsRecordEveryChangeOnce) {
  SafetyMonitor m = Monitor();
  for (int i = 0; i < 10; ++i) m.Decide(Fresh(i * 0.1));
  SafetyInputs in = Fresh(1.0);
  in.command_W.reset();
  m.Decide(in);
  m.Decide(Fresh(1.1));
  ASSERT_EQ(m.events().size(), 3u);
  EXPECT_EQ(m.events()[0].action, SafetyAction::kFly);
  EXPECT_EQ(m.events()[1].action, SafetyAction::kHover);
  EXPECT_EQ(m.events()[2].action, SafetyAction::kFly);
}

TEST(Safety, OptionsAreValidated) {
  SafetyOptions o;
  o.lost_land_s = 0.2;  // below lost_hover_s
  EXPECT_THROW(Monitor(o), Error);
  o = {};
  o.max_speed_m_s = -1;
  EXPECT_THROW(Monitor(o), Error);
}

}  // namespace
}  // namespace cwp
