#include "cwp/sim/vehicle.h"

#include <gtest/gtest.h>

#include "cwp/core/error.h"

namespace cwp {
namespace {

const Eigen::Vector3d kStart(0.0, 0.0, 2.0);

// Flies `v_cmd` for `seconds` in steps of `dt` and returns the state after each step.
std::vector<VehicleState> Fly(Vehicle& v, const Eigen::Vector3d& v_cmd, double seconds,
                              double dt = 1.0 / 30.0) {
  std::vector<VehicleState> out;
  for (double t = 0; t < seconds - 1e-9; t += dt) {
    v.Advance(v_cmd, dt);
    out.push_back(v.state());
  }
  return out;
}

TEST(KinematicVehicle, IntegratesTheCommandExactly) {
  KinematicVehicle v;
  v.Reset(kStart);
  Fly(v, Eigen::Vector3d(0.3, -0.2, 0.1), 2.0, 0.1);
  EXPECT_NEAR((v.state().p_WB - (kStart + 2.0 * Eigen::Vector3d(0.3, -0.2, 0.1))).norm(), 0, 1e-12);
  EXPECT_NEAR(v.state().t, 2.0, 1e-12);
}

// At rest with a zero command, the cascade holds the hover: position and level
// attitude unchanged to 1e-6 (the hover thrust is exact, so only rounding moves it).
TEST(Quadrotor, HoverHoldsAltitude) {
  for (const auto& params : {QuadrotorParams::Quad450(), QuadrotorParams::Tello()}) {
    Quadrotor q(params, QuadrotorOptions());
    q.Reset(kStart);
    Fly(q, Eigen::Vector3d::Zero(), 10.0);
    EXPECT_NEAR((q.state().p_WB - kStart).norm(), 0.0, 1e-6) << params.name;
    EXPECT_NEAR(q.state().q_WB.angularDistance(Eigen::Quaterniond::Identity()), 0.0, 1e-6);
    EXPECT_NEAR(q.state().motor_thrust_N.sum(), params.mass_kg * 9.81, 1e-6);
  }
}

// A velocity step is tracked with the lag of the velocity loop: the 63% rise time
// is near the loop's time constant 1 / vel_p_xy = 0.56 s (within [0.3, 1.0] s,
// since attitude and motor lags add to it), and the error is below 2% after 5 s.
TEST(Quadrotor, VelocityStepTrackedWithConfiguredLag) {
  Quadrotor q(QuadrotorParams::Quad450(), QuadrotorOptions());
  q.Reset(kStart);
  const auto states = Fly(q, Eigen::Vector3d(1.0, 0, 0), 6.0, 0.01);
  double rise = -1;
  for (const auto& s : states)
    if (rise < 0 && s.v_WB.x() >= 0.632) rise = s.t;
  EXPECT_GT(rise, 0.3);
  EXPECT_LT(rise, 1.0);
  EXPECT_NEAR(states.back().v_WB.x(), 1.0, 0.02);
  double max_alt_error = 0, max_lateral = 0;
  for (const auto& s : states) {
    max_alt_error = std::max(max_alt_error, std::abs(s.p_WB.z() - kStart.z()));
    max_lateral = std::max(max_lateral, std::abs(s.v_WB.y()));
  }
  EXPECT_LT(max_alt_error, 0.05);  // tilting does not cost altitude (thrust projection)
  EXPECT_LT(max_lateral, 1e-6);    // no coupling into y
}

// While accelerating toward +x the thrust axis z_B leans toward +x (and the body
// pitches nose-down in FLU: rotation about +y is positive); braking leans it back.
TEST(Quadrotor, TiltDirectionMatchesAcceleration) {
  Quadrotor q(QuadrotorParams::Quad450(), QuadrotorOptions());
  q.Reset(kStart);
  const auto accel = Fly(q, Eigen::Vector3d(1.0, 0, 0), 0.5, 0.01);
  const Eigen::Vector3d z_B = accel.back().q_WB * Eigen::Vector3d::UnitZ();
  EXPECT_GT(z_B.x(), 0.05);
  EXPECT_GT(accel.back().v_WB.x(), 0.1);
  Fly(q, Eigen::Vector3d(1.0, 0, 0), 5.0);
  const auto brake = Fly(q, Eigen::Vector3d(0.0, 0, 0), 0.5, 0.01);
  EXPECT_LT((brake.back().q_WB * Eigen::Vector3d::UnitZ()).x(), -0.05);
  // Same for y.
  q.Reset(kStart);
  const auto side = Fly(q, Eigen::Vector3d(0, -1.0, 0), 0.5, 0.01);
  EXPECT_LT((side.back().q_WB * Eigen::Vector3d::UnitZ()).y(), -0.05);
}

TEST(Quadrotor, MotorsSaturateButStayInLimits) {
  const QuadrotorParams p = QuadrotorParams::Quad450();
  Quadrotor q(p, QuadrotorOptions());
  q.Reset(kStart);
  const auto states = Fly(q, Eigen::Vector3d(8.0, 0, 20.0), 2.0, 0.01);
  EXPECT_GT(q.saturated_steps(), 0);
  for (const auto& s : states) {
    EXPECT_GE(s.motor_thrust_N.minCoeff(), -1e-9);
    EXPECT_LE(s.motor_thrust_N.maxCoeff(), p.max_motor_thrust_N + 1e-9);
    // Tilt limit: the thrust axis stays within max_tilt (plus transient overshoot).
    const double tilt = std::acos((s.q_WB * Eigen::Vector3d::UnitZ()).z());
    EXPECT_LT(tilt, QuadrotorOptions().max_tilt_rad + 0.15);
  }
}

// Latency delays the response by exactly the latency (it is a multiple of the
// physics step here, so the two runs see the same inputs shifted in time).
TEST(Quadrotor, CommandLatencyShiftsTheResponse) {
  QuadrotorOptions lag;
  lag.command_latency_s = 0.2;
  Quadrotor a(QuadrotorParams::Quad450(), QuadrotorOptions()), b(QuadrotorParams::Quad450(), lag);
  a.Reset(kStart);
  b.Reset(kStart);
  const auto ra = Fly(a, Eigen::Vector3d(0.5, 0, 0), 2.0, 0.05);
  const auto rb = Fly(b, Eigen::Vector3d(0.5, 0, 0), 2.0, 0.05);
  EXPECT_LT(std::abs(rb[2].v_WB.x()), 1e-9);  // t = 0.15 s: nothing yet
  for (size_t i = 0; i + 4 < ra.size(); ++i)
    EXPECT_NEAR(rb[i + 4].v_WB.x(), ra[i].v_WB.x(), 1e-9) << i;
}

TEST(Quadrotor, DisturbancesAreSeededAndBounded) {
  QuadrotorOptions o;
  o.wind_gust_std_m_s = 1.0;
  o.velocity_noise_std_m_s = 0.05;
  o.seed = 5;
  Quadrotor a(QuadrotorParams::Quad450(), o), b(QuadrotorParams::Quad450(), o);
  o.seed = 6;
  Quadrotor c(QuadrotorParams::Quad450(), o);
  for (Quadrotor* q : {&a, &b, &c}) q->Reset(kStart);
  Fly(a, Eigen::Vector3d::Zero(), 5.0);
  Fly(b, Eigen::Vector3d::Zero(), 5.0);
  Fly(c, Eigen::Vector3d::Zero(), 5.0);
  EXPECT_EQ(a.state().p_WB, b.state().p_WB);  // same seed: identical
  EXPECT_NE(a.state().p_WB, c.state().p_WB);
  // Gusts push it around, the velocity loop holds it near hover.
  EXPECT_GT((a.state().p_WB - kStart).norm(), 1e-3);
  EXPECT_LT((a.state().p_WB - kStart).norm(), 1.0);
  // Reset restarts the random streams.
  a.Reset(kStart);
  Fly(a, Eigen::Vector3d::Zero(), 5.0);
  EXPECT_EQ(a.state().p_WB, b.state().p_WB);
}

// The Tello's drag (0.5 1/s relative to its mass) leaves an error that only the
// integral term removes (time constant ~ vel_p / vel_i = 4.5 s), hence 10 s.
TEST(Quadrotor, TelloTracksHalfAMetrePerSecond) {
  Quadrotor q(QuadrotorParams::Tello(), QuadrotorOptions());
  q.Reset(kStart);
  Fly(q, Eigen::Vector3d(0, 0.5, 0.2), 10.0);
  EXPECT_NEAR((q.state().v_WB - Eigen::Vector3d(0, 0.5, 0.2)).norm(), 0.0, 0.02);
}

TEST(Quadrotor, RejectsInvalidSettings) {
  QuadrotorParams p = QuadrotorParams::Quad450();
  p.max_motor_thrust_N = 3.0;  // 12 N < 1.2 m g
  EXPECT_THROW(Quadrotor(p, QuadrotorOptions()), Error);
  QuadrotorOptions o;
  o.physics_rate_hz = 10;
  EXPECT_THROW(Quadrotor(QuadrotorParams::Quad450(), o), Error);
  Quadrotor q(QuadrotorParams::Quad450(), QuadrotorOptions());
  EXPECT_THROW(q.Advance(Eigen::Vector3d::Zero(), 0.0), Error);
  EXPECT_THROW(q.Advance(Eigen::Vector3d(NAN, 0, 0), 0.1), Error);
}

}  // namespace
}  // namespace cwp
