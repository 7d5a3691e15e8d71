#include "cwp/systems/system.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "cwp/core/error.h"

namespace cwp {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

Controller Nominal(const System& system) {
  return [&system](const Eigen::VectorXd& x) { return system.NominalControl(x); };
}

Controller Zero(int m) {
  return [m](const Eigen::VectorXd&) { return Eigen::VectorXd::Zero(m).eval(); };
}

/// The closed loop xdot = (A + BK) x of the linear system as an autonomous plant
/// (its action is ignored), to compare RK4 with exp((A + BK) t) x0.
class AutonomousClosedLoop : public LinearSystem {
 public:
  Eigen::VectorXd Dynamics(const Eigen::VectorXd& x, const Eigen::VectorXd&) const override {
    return ClosedLoopA() * x;
  }
};

TEST(LinearSystemTest, RolloutMatchesMatrixExponential) {
  const AutonomousClosedLoop system;
  const Eigen::MatrixXd M = system.ClosedLoopA();
  RolloutOptions options;  // 0.02 s, 10 RK4 substeps
  options.horizon = 8.0;
  const Eigen::Vector3d x0(1.0, -0.5, 0.8);
  const Trajectory traj = Rollout(system, Zero(1), x0, options, nullptr);
  ASSERT_EQ(traj.size(), 401);
  double max_error = 0.0;
  for (int i = 0; i < traj.size(); ++i) {
    const Eigen::VectorXd exact = (M * traj.t(i)).exp() * x0;
    max_error = std::max(max_error, (traj.x.row(i).transpose() - exact).norm());
  }
  EXPECT_LT(max_error, 1e-6);
}

TEST(LinearSystemTest, ZeroOrderHoldRolloutMatchesExactDiscretization) {
  // With u_i = K x_i held over each period, x_{i+1} = (Ad + Bd K) x_i where
  // [Ad Bd; 0 I] = exp([A B; 0 0] dt).
  const LinearSystem system;
  RolloutOptions options;
  options.horizon = 8.0;
  const double dt = options.sample_period;
  Eigen::MatrixXd augmented = Eigen::MatrixXd::Zero(4, 4);
  augmented.topLeftCorner(3, 3) = system.A();
  augmented.topRightCorner(3, 1) = system.B();
  const Eigen::MatrixXd phi = (augmented * dt).exp();
  const Eigen::MatrixXd step = phi.topLeftCorner(3, 3) + phi.topRightCorner(3, 1) * system.K();
  const Eigen::Vector3d x0(-1.0, 1.0, 1.0);
  const Trajectory traj = Rollout(system, Nominal(system), x0, options, nullptr);
  Eigen::VectorXd exact = x0;
  double max_error = 0.0;
  for (int i = 0; i < traj.size(); ++i) {
    max_error = std::max(max_error, (traj.x.row(i).transpose() - exact).norm());
    EXPECT_NEAR(traj.u(i, 0), (system.K() * exact)(0), 1e-6);
    exact = step * exact;
  }
  EXPECT_LT(max_error, 1e-6);
  // And it is close to (but, because of the hold, not exactly) the continuous loop.
  const Eigen::VectorXd continuous = (system.ClosedLoopA() * 1.0).exp() * x0;
  EXPECT_LT((traj.x.row(50).transpose() - continuous).norm(), 0.05);
}

TEST(LinearSystemTest, IsNonNormalAsClaimed) {
  const LinearSystem system;
  const Eigen::MatrixXd M = system.ClosedLoopA();
  const Eigen::VectorXcd closed = M.eigenvalues();
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(closed(i).real(), -0.4) << i;
    EXPECT_GT(closed(i).real(), -3.5) << i;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> sym(M + M.transpose());
  EXPECT_GT(sym.eigenvalues().maxCoeff(), 1.0);                // |x|^2 grows along some directions
  EXPECT_GT(system.A().eigenvalues().real().maxCoeff(), 0.5);  // open-loop unstable
  // Exact poles of the design: -1, -2, -3.
  std::vector<double> poles;
  for (int i = 0; i < 3; ++i) poles.push_back(closed(i).real());
  std::sort(poles.begin(), poles.end());
  EXPECT_NEAR(poles[0], -3.0, 1e-9);
  EXPECT_NEAR(poles[1], -2.0, 1e-9);
  EXPECT_NEAR(poles[2], -1.0, 1e-9);
}

TEST(LinearSystemTest, NominalControlConvergesAndStaysLinear) {
  const LinearSystem system;
  RolloutOptions options;
  options.horizon = system.default_horizon();
  const Dataset data = RolloutMany(system, Nominal(system), system.GridStarts(27), options, 1);
  ASSERT_EQ(data.trajectories.size(), 26u);
  for (const Trajectory& traj : data.trajectories) {
    EXPECT_TRUE(EvaluateTrajectory(traj).converged) << traj.label;
    EXPECT_LT(traj.u.cwiseAbs().maxCoeff(), system.action_bound()(0)) << traj.label;
  }
}

TEST(LinearSystemTest, StopsEarlyWhenDiverging) {
  const LinearSystem system;  // A is unstable: u = 0 diverges
  RolloutOptions options;
  options.horizon = 100.0;
  options.divergence_norm = 10.0;
  const Trajectory traj = Rollout(system, Zero(1), Eigen::Vector3d(1, 1, 1), options, nullptr);
  ASSERT_GE(traj.size(), 2);
  EXPECT_LT(traj.size(), 5001);
  EXPECT_GT(traj.x.row(traj.size() - 1).norm(), 10.0);
  EXPECT_LE(traj.x.row(traj.size() - 2).norm(), 10.0);
}

TEST(RolloutTest, RecordsSamplesAndDerivatives) {
  const PendulumSystem system;
  RolloutOptions options;
  options.sample_period = 0.05;
  options.horizon = 1.0;
  const Trajectory traj =
      Rollout(system, Nominal(system), Eigen::Vector2d(0.3, -0.2), options, nullptr);
  ASSERT_EQ(traj.size(), 21);
  ASSERT_EQ(traj.x.cols(), 2);
  ASSERT_EQ(traj.u.cols(), 1);
  ASSERT_EQ(traj.xdot.rows(), 21);
  for (int i = 0; i < traj.size(); ++i) {
    EXPECT_NEAR(traj.t(i), 0.05 * i, 1e-12);
    const Eigen::VectorXd x = traj.x.row(i).transpose();
    const Eigen::VectorXd u = traj.u.row(i).transpose();
    EXPECT_LE((u - system.NominalControl(x).cwiseMax(-8.0).cwiseMin(8.0)).norm(), 1e-12);
    EXPECT_LE((traj.xdot.row(i).transpose() - system.Dynamics(x, u)).norm(), 1e-12);
  }
  options.record_xdot = false;
  const Trajectory bare =
      Rollout(system, Nominal(system), Eigen::Vector2d(0.3, -0.2), options, nullptr);
  EXPECT_EQ(bare.xdot.size(), 0);
  EXPECT_EQ(bare.x, traj.x);
}

TEST(PendulumSystemTest, RolloutConservesEnergyWithoutDampingAndTorque) {
  PendulumSystem system;
  system.damping = 0.0;
  RolloutOptions options;
  options.horizon = 5.0;
  const Trajectory traj = Rollout(system, Zero(1), Eigen::Vector2d(0.05, 0.0), options, nullptr);
  const double m = system.mass_kg, l = system.length_m, g = system.gravity;
  auto energy = [&](int i) {
    return 0.5 * m * l * l * traj.x(i, 1) * traj.x(i, 1) + m * g * l * std::cos(traj.x(i, 0));
  };
  const double e0 = energy(0);
  double max_relative = 0.0;
  for (int i = 0; i < traj.size(); ++i) {
    max_relative = std::max(max_relative, std::abs(energy(i) - e0) / std::abs(e0));
  }
  EXPECT_LT(max_relative, 1e-6);
  // It does fall from upright: the swing passes the hanging position.
  EXPECT_GT(traj.x.col(0).cwiseAbs().maxCoeff(), 3.0);
}

TEST(PendulumSystemTest, NominalControlStabilizesTheBoxSlowlyWithSaturation) {
  const PendulumSystem system;
  EXPECT_LT(system.torque_limit, system.mass_kg * system.gravity * system.length_m);
  RolloutOptions options;
  options.horizon = system.default_horizon();
  for (const bool grid : {true, false}) {
    const std::vector<Eigen::VectorXd> starts =
        grid ? system.GridStarts(25) : system.RandomStarts(50, 2024);
    const Dataset data = RolloutMany(system, Nominal(system), starts, options, 3);
    std::vector<ClosedLoopMetrics> metrics;
    for (const Trajectory& traj : data.trajectories) {
      metrics.push_back(EvaluateTrajectory(traj));
      EXPECT_TRUE(metrics.back().converged) << traj.label;
      EXPECT_LT(metrics.back().settling_time, 6.0) << traj.label;
    }
    const ClosedLoopSummary summary = Summarize(metrics);
    EXPECT_EQ(summary.converged_fraction, 1.0);
    // Slow: 2% settling time around 3-5 s leaves room for a better controller.
    EXPECT_GT(summary.median_settling_time, 3.0);
    EXPECT_LT(summary.median_settling_time, 5.0);
  }
  // Saturation is active on the extreme starts, and never exceeded.
  for (const Eigen::Vector2d& x0 : {Eigen::Vector2d(0.5, 1.0), Eigen::Vector2d(-0.5, -1.0)}) {
    const Trajectory traj = Rollout(system, Nominal(system), x0, options, nullptr);
    EXPECT_DOUBLE_EQ(traj.u.cwiseAbs().maxCoeff(), system.torque_limit);
  }
}

TEST(PendulumSystemTest, SaturatedStrongerLawIsFaster) {
  // The room left for D-learning: a saturated PD with larger gains settles in < 2 s.
  PendulumSystem fast;
  fast.kp = 30.0;
  fast.kd = 6.0;
  RolloutOptions options;
  options.horizon = 6.0;
  const Dataset data = RolloutMany(fast, Nominal(fast), fast.GridStarts(25), options, 0);
  std::vector<ClosedLoopMetrics> metrics;
  for (const Trajectory& traj : data.trajectories) metrics.push_back(EvaluateTrajectory(traj));
  const ClosedLoopSummary summary = Summarize(metrics);
  EXPECT_EQ(summary.converged_fraction, 1.0);
  EXPECT_LT(summary.median_settling_time, 2.0);
}

void ExpectPbvsConverges(const MulticopterPositionSystem& system, bool expect_saturation) {
  RolloutOptions options;
  options.sample_period = system.default_sample_period();
  options.horizon = system.default_horizon();
  const Dataset data = RolloutMany(system, Nominal(system), system.GridStarts(64), options, 5);
  ASSERT_EQ(data.trajectories.size(), 64u);
  double max_speed = 0.0;
  for (const Trajectory& traj : data.trajectories) {
    EXPECT_TRUE(EvaluateTrajectory(traj).converged) << traj.label;
    max_speed = std::max(max_speed, traj.u.cwiseAbs().maxCoeff());
    max_speed = std::max(max_speed, traj.xdot.cwiseAbs().maxCoeff());
    for (int i = 1; i < traj.size(); ++i) {
      ASSERT_LT(traj.x.row(i).norm(), traj.x.row(i - 1).norm()) << traj.label << " sample " << i;
    }
  }
  EXPECT_LE(max_speed, system.v_max);
  if (expect_saturation) {
    EXPECT_DOUBLE_EQ(max_speed, system.v_max);
  }
}

TEST(MulticopterTest, PbvsConvergesMonotonicallyWithinSpeedLimit) {
  ExpectPbvsConverges(MulticopterPositionSystem(), /*expect_saturation=*/false);
  MulticopterPositionSystem wide;  // a box where gain * |x| > v_max
  wide.box_half_extent_m = Eigen::Vector3d(2.0, 1.5, 1.0);
  wide.v_max = 0.5;
  ExpectPbvsConverges(wide, /*expect_saturation=*/true);
}

TEST(StartsTest, GridAndRandomStartsFillTheBox) {
  const LinearSystem linear;
  const std::vector<Eigen::VectorXd> grid = linear.GridStarts(27);
  ASSERT_EQ(grid.size(), 26u);  // 3^3 minus the origin
  for (const Eigen::VectorXd& x : grid) {
    EXPECT_GT(x.norm(), 0.5);
    EXPECT_LE(x.cwiseAbs().maxCoeff(), 1.0);
  }
  const PendulumSystem pendulum;
  const std::vector<Eigen::VectorXd> pgrid = pendulum.GridStarts(25);
  ASSERT_EQ(pgrid.size(), 24u);
  EXPECT_DOUBLE_EQ(pgrid.front()(0), -0.5);
  EXPECT_DOUBLE_EQ(pgrid.front()(1), -1.0);
  EXPECT_EQ(pendulum.GridStarts(16).size(), 16u);  // even grid: origin not a point

  const std::vector<Eigen::VectorXd> random = linear.RandomStarts(200, 9);
  ASSERT_EQ(random.size(), 200u);
  for (const Eigen::VectorXd& x : random) {
    EXPECT_GE(x.norm(), 0.05);
    EXPECT_LE(x.cwiseAbs().maxCoeff(), 1.0);
  }
  EXPECT_EQ(linear.RandomStarts(200, 9)[17], random[17]);
  EXPECT_NE(linear.RandomStarts(200, 10)[17], random[17]);
  const MulticopterPositionSystem drone;
  for (const Eigen::VectorXd& x : drone.RandomStarts(100, 1)) {
    EXPECT_LE(x.cwiseAbs().maxCoeff(), 0.8);
    EXPECT_LE(std::abs(x(1)), 0.4);
    EXPECT_LE(std::abs(x(2)), 0.4);
  }
}

Trajectory Exponential(const Eigen::Vector3d& x0, double rate, double dt, double horizon) {
  const int count = static_cast<int>(std::lround(horizon / dt)) + 1;
  Trajectory traj;
  traj.t = Eigen::VectorXd::LinSpaced(count, 0.0, horizon);
  traj.x.resize(count, 3);
  traj.u = Eigen::MatrixXd::Zero(count, 1);
  for (int i = 0; i < count; ++i) traj.x.row(i) = (x0 * std::exp(-rate * traj.t(i))).transpose();
  return traj;
}

TEST(MetricsTest, SyntheticExponential) {
  const Trajectory traj = Exponential(Eigen::Vector3d(1.0, -2.0, 0.5), 2.0, 0.02, 6.0);
  const ClosedLoopMetrics metrics = EvaluateTrajectory(traj, 0.02);
  EXPECT_NEAR(metrics.decay_rate, 2.0, 1e-6);
  EXPECT_NEAR(metrics.settling_time, std::log(50.0) / 2.0, 1e-9);
  EXPECT_TRUE(metrics.converged);
  EXPECT_NEAR(metrics.max_norm_ratio, 1.0, 1e-12);
  EXPECT_NEAR(metrics.final_norm, std::sqrt(5.25) * std::exp(-12.0), 1e-12);
  // 5% settling time and a coarse sampling: still exact (log-linear interpolation).
  const Trajectory coarse = Exponential(Eigen::Vector3d(0.0, 3.0, 0.0), 0.5, 0.25, 20.0);
  EXPECT_NEAR(EvaluateTrajectory(coarse, 0.05).settling_time, std::log(20.0) / 0.5, 1e-9);
  EXPECT_NEAR(EvaluateTrajectory(coarse, 0.05).decay_rate, 0.5, 1e-9);
}

TEST(MetricsTest, DivergingAndOvershootingTrajectories) {
  const Trajectory growing = Exponential(Eigen::Vector3d(0.1, 0.0, 0.0), -1.0, 0.1, 2.0);
  const ClosedLoopMetrics grow = EvaluateTrajectory(growing);
  EXPECT_FALSE(grow.converged);
  EXPECT_TRUE(std::isinf(grow.settling_time));
  EXPECT_NEAR(grow.decay_rate, -1.0, 1e-9);
  EXPECT_NEAR(grow.max_norm_ratio, std::exp(2.0), 1e-9);

  // Overshoot then settle: the settling time counts the last entry into the band.
  Trajectory bump;
  bump.t = Eigen::VectorXd::LinSpaced(5, 0.0, 4.0);
  bump.x.resize(5, 1);
  bump.x << 1.0, 0.01, 3.0, 0.01, 0.001;
  bump.u = Eigen::MatrixXd::Zero(5, 1);
  const ClosedLoopMetrics m = EvaluateTrajectory(bump, 0.02);
  EXPECT_TRUE(m.converged);
  EXPECT_NEAR(m.settling_time, 2.0 + std::log(3.0 / 0.02) / std::log(3.0 / 0.01), 1e-12);
  EXPECT_DOUBLE_EQ(m.max_norm_ratio, 3.0);

  Trajectory one;
  one.t = Eigen::VectorXd::Zero(1);
  one.x = Eigen::MatrixXd::Ones(1, 1);
  EXPECT_THROW(EvaluateTrajectory(one), Error);
  EXPECT_THROW(EvaluateTrajectory(bump, 0.0), Error);
}

TEST(MetricsTest, Summarize) {
  std::vector<ClosedLoopMetrics> metrics(4);
  const double inf = std::numeric_limits<double>::infinity();
  const double settling[] = {1.0, 3.0, 2.0, inf};
  const double decay[] = {4.0, 1.0, 2.0, -1.0};
  for (int i = 0; i < 4; ++i) {
    metrics[i].converged = std::isfinite(settling[i]);
    metrics[i].settling_time = settling[i];
    metrics[i].decay_rate = decay[i];
    metrics[i].final_norm = i;
    metrics[i].max_norm_ratio = 1.0 + i;
  }
  const ClosedLoopSummary summary = Summarize(metrics);
  EXPECT_EQ(summary.count, 4);
  EXPECT_DOUBLE_EQ(summary.converged_fraction, 0.75);
  EXPECT_DOUBLE_EQ(summary.median_settling_time, 2.0);
  EXPECT_DOUBLE_EQ(summary.median_decay_rate, 1.5);
  EXPECT_DOUBLE_EQ(summary.median_final_norm, 1.5);
  EXPECT_DOUBLE_EQ(summary.max_overshoot, 4.0);
  EXPECT_TRUE(std::isinf(Summarize({}).median_settling_time));
}

TEST(ExplorationTest, NoiseIsReproducibleAndOrderIndependent) {
  const PendulumSystem system;
  RolloutOptions options;
  options.horizon = 2.0;
  options.exploration_noise = 0.1;
  const std::vector<Eigen::VectorXd> starts = system.GridStarts(9);
  const Dataset a = RolloutMany(system, Nominal(system), starts, options, 42, "run");
  const Dataset b = RolloutMany(system, Nominal(system), starts, options, 42, "run");
  const Dataset c = RolloutMany(system, Nominal(system), starts, options, 43, "run");
  ASSERT_EQ(a.trajectories.size(), starts.size());
  EXPECT_NO_THROW(a.Validate());
  EXPECT_TRUE(a.has_xdot);
  EXPECT_EQ(a.n, 2);
  EXPECT_EQ(a.m, 1);
  for (size_t i = 0; i < starts.size(); ++i) {
    EXPECT_EQ(a.trajectories[i].label, "run" + std::to_string(i));
    EXPECT_EQ(a.trajectories[i].x, b.trajectories[i].x);
    EXPECT_EQ(a.trajectories[i].u, b.trajectories[i].u);
    EXPECT_GT((a.trajectories[i].u - c.trajectories[i].u).cwiseAbs().maxCoeff(), 1e-3);
  }
  // Trajectory i does not depend on the others: a prefix of the starts gives
  // the same first trajectories.
  const std::vector<Eigen::VectorXd> prefix(starts.begin(), starts.begin() + 3);
  const Dataset p = RolloutMany(system, Nominal(system), prefix, options, 42, "run");
  for (int i = 0; i < 3; ++i) EXPECT_EQ(p.trajectories[i].u, a.trajectories[i].u);

  // Noise 0: the rng is not used, identical to a noiseless rollout without one.
  options.exploration_noise = 0.0;
  std::mt19937_64 rng(7);
  const Trajectory with_rng = Rollout(system, Nominal(system), starts[0], options, &rng);
  const Trajectory without = Rollout(system, Nominal(system), starts[0], options, nullptr);
  EXPECT_EQ(with_rng.x, without.x);
  EXPECT_EQ(with_rng.u, without.u);
  EXPECT_EQ(rng(), std::mt19937_64(7)());

  // Noise needs an rng; the origin stays an equilibrium under noise.
  options.exploration_noise = 0.5;
  EXPECT_THROW(Rollout(system, Nominal(system), starts[0], options, nullptr), Error);
  const Trajectory origin =
      Rollout(system, Nominal(system), Eigen::Vector2d::Zero(), options, &rng);
  EXPECT_EQ(origin.x.cwiseAbs().maxCoeff(), 0.0);
}

TEST(FactoryTest, MakeSystemByName) {
  for (const std::string& name : SystemNames()) {
    const std::unique_ptr<System> system = MakeSystem(name);
    ASSERT_NE(system, nullptr);
    EXPECT_EQ(system->name(), name);
    EXPECT_EQ(system->action_bound().size(), system->action_dim());
    EXPECT_EQ(system->NominalControl(Eigen::VectorXd::Zero(system->state_dim())).norm(), 0.0);
    EXPECT_EQ(system
                  ->Dynamics(Eigen::VectorXd::Zero(system->state_dim()),
                             Eigen::VectorXd::Zero(system->action_dim()))
                  .norm(),
              0.0);
  }
  try {
    MakeSystem("quadrotor");
    FAIL() << "expected cwp::Error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr("quadrotor"), HasSubstr("linear"), HasSubstr("pendulum"),
                                HasSubstr("multicopter")));
  }
}

TEST(RolloutOptionsTest, ValidateRejectsBadValues) {
  EXPECT_NO_THROW(RolloutOptions().Validate());
  auto expect_error = [](RolloutOptions options, const std::string& field,
                         const std::string& value) {
    try {
      options.Validate();
      ADD_FAILURE() << "expected cwp::Error for " << field;
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), AllOf(HasSubstr(field), HasSubstr(value)));
    }
  };
  RolloutOptions o;
  o.sample_period = -1.0;
  expect_error(o, "sample_period", "-1");
  o = {};
  o.sample_period = std::nan("");
  expect_error(o, "sample_period", "nan");
  o = {};
  o.substeps = 0;
  expect_error(o, "substeps", "0");
  o = {};
  o.horizon = 0.01;
  expect_error(o, "horizon", "0.01");
  o = {};
  o.exploration_noise = -0.25;
  expect_error(o, "exploration_noise", "-0.25");
  o = {};
  o.divergence_norm = 0.0;
  expect_error(o, "divergence_norm", "0");
  // Rollout validates its options and shapes too.
  const LinearSystem system;
  o = {};
  o.substeps = 0;
  EXPECT_THROW(Rollout(system, Zero(1), Eigen::Vector3d::Ones(), o, nullptr), Error);
  EXPECT_THROW(Rollout(system, Zero(1), Eigen::Vector2d::Ones(), {}, nullptr), Error);
  EXPECT_THROW(Rollout(system, Zero(2), Eigen::Vector3d::Ones(), {}, nullptr), Error);
}

}  // namespace
}  // namespace cwp
