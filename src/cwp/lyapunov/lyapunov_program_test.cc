#include "cwp/lyapunov/lyapunov_program.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "cwp/core/error.h"
#include "cwp/systems/linear_trajectories.h"

namespace cwp {
namespace {

// Trajectories of xdot = A x from random starts on the unit sphere, sampled every dt
// over `horizon` seconds; xdot = A x recorded when `with_xdot`.
Dataset LinearData(const Eigen::MatrixXd& A, int num_traj, double horizon, double dt,
                   std::uint64_t seed, bool with_xdot = true) {
  const int N = static_cast<int>(std::round(horizon / dt)) + 1;
  return SampleLinearTrajectories(A, num_traj, N, dt, seed, with_xdot);
}
const auto Expm = ExpmRk4;

double MaxEig(const Eigen::MatrixXd& S) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (S + S.transpose()));
  return eig.eigenvalues().maxCoeff();
}
double MinEig(const Eigen::MatrixXd& S) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (S + S.transpose()));
  return eig.eigenvalues().minCoeff();
}

// Smallest decrease rate (V(x_i) - V(x_{i+1})) / (dt |x_i|^2) of V = x'Px on the data.
double MinRate(const Dataset& data, const Eigen::MatrixXd& P) {
  double rate = std::numeric_limits<double>::infinity();
  for (const auto& tr : data.trajectories) {
    for (int i = 0; i + 1 < tr.size(); ++i) {
      const Eigen::VectorXd x = tr.x.row(i).transpose(), y = tr.x.row(i + 1).transpose();
      const double dt = tr.t(i + 1) - tr.t(i);
      rate = std::min(rate, (x.dot(P * x) - y.dot(P * y)) / (dt * x.squaredNorm()));
    }
  }
  return rate;
}

// 3x3 Hurwitz (eigenvalues -1, -2, -0.5) and strongly non-normal: A + A' is indefinite.
Eigen::MatrixXd NonNormalA() {
  Eigen::MatrixXd A(3, 3);
  A << -1.0, 5.0, 0.0,  //
      0.0, -2.0, 4.0,   //
      0.0, 0.0, -0.5;
  return A;
}

TEST(LyapunovProgram, GoldenNonNormalSystemDifferenceForm) {
  const Eigen::MatrixXd A = NonNormalA();
  ASSERT_GT(MaxEig(A + A.transpose()), 0.0);  // |x|^2 is not a Lyapunov function
  const double dt = 0.02;
  const Dataset data = LinearData(A, 40, 6.0, dt, 7);
  // P = I does not certify: some sample has |x| increasing.
  EXPECT_LT(MinRate(data, Eigen::MatrixXd::Identity(3, 3)), 0.0);

  const LyapunovSummary s = SolveLyapunov(data, LyapunovOptions{});
  SCOPED_TRACE(s.BriefReport());
  EXPECT_EQ(s.solver_status, "pdOPT");  // dense IPM converged, no SDPA fallback
  EXPECT_EQ(s.solver_fallbacks, 0);
  EXPECT_TRUE(s.certified);
  EXPECT_EQ(s.satisfied_fraction, 1.0);
  EXPECT_GT(s.eta, 0.0);
  EXPECT_GT(MinEig(s.P), 0.0);
  // Continuous Lyapunov inequality, exactly (eigenvalues computed by Eigen).
  EXPECT_LT(MaxEig(A.transpose() * s.P + s.P * A), 0.0);
  // Discrete one for the sampling period.
  const Eigen::MatrixXd Phi = Expm(A, dt);
  EXPECT_LT(MaxEig(Phi.transpose() * s.P * Phi - s.P), 0.0);
  // The learned P is far from the identity (normalized to lambda_max = 1).
  EXPECT_GT((s.P - Eigen::MatrixXd::Identity(3, 3)).norm(), 0.1);
  EXPECT_NEAR(s.k2, 1.0, 1e-4);  // the normalization is active at the optimum
  EXPECT_EQ(s.num_constraints, 40 * 300);
}

TEST(LyapunovProgram, Golden2x2) {
  Eigen::MatrixXd A(2, 2);
  A << -1.0, 8.0, 0.0, -2.0;
  const Dataset data = LinearData(A, 30, 5.0, 0.02, 3);
  EXPECT_LT(MinRate(data, Eigen::MatrixXd::Identity(2, 2)), 0.0);
  const LyapunovSummary s = SolveLyapunov(data, LyapunovOptions{});
  SCOPED_TRACE(s.BriefReport());
  EXPECT_TRUE(s.certified);
  EXPECT_LT(MaxEig(A.transpose() * s.P + s.P * A), 0.0);
  EXPECT_LT(MaxEig(Expm(A, 0.02).transpose() * s.P * Expm(A, 0.02) - s.P), 0.0);
}

// Random matrices with max real eigenvalue exactly +0.3.
Eigen::MatrixXd RandomUnstable(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = normal(rng);
  const double re = Eigen::EigenSolver<Eigen::MatrixXd>(M).eigenvalues().real().maxCoeff();
  return M - (re - 0.3) * Eigen::MatrixXd::Identity(n, n);
}

TEST(LyapunovProgram, UnstableDataNeverCertified) {
  // A horizon of 15 s lets the unstable mode dominate (e^{0.3*15} = 90): then every
  // PD P has V increasing on some samples, and a singular P (which could decrease on
  // finite data) fails the lambda_min margin.
  for (int seed = 1; seed <= 20; ++seed) {
    const int n = 2 + seed % 3;
    const Eigen::MatrixXd A = RandomUnstable(n, 100 + seed);
    const Dataset data = LinearData(A, 10, 15.0, 0.05, seed, false);
    const LyapunovSummary s = SolveLyapunov(data, LyapunovOptions{});
    SCOPED_TRACE(::testing::Message() << "seed " << seed << " n " << n << ": " << s.BriefReport());
    EXPECT_FALSE(s.certified);
    EXPECT_TRUE(s.eta <= LyapunovOptions{}.eta_tolerance * s.rho ||
                s.k1 <= LyapunovOptions{}.sigma_tolerance);
    EXPECT_EQ(s.alpha, 0.0);
    EXPECT_EQ(s.lambda, 0.0);
  }
  // Growing oscillation: eigenvalues 0.1 +- 2i, every trajectory grows.
  Eigen::MatrixXd A(2, 2);
  A << 0.1, 2.0, -2.0, 0.1;
  const LyapunovSummary s = SolveLyapunov(LinearData(A, 10, 10.0, 0.05, 5, false), {});
  SCOPED_TRACE(s.BriefReport());
  EXPECT_FALSE(s.certified);
  EXPECT_LE(s.eta, 0.0);  // rotation-invariant growth: no P decreases on a full turn
}

TEST(LyapunovProgram, DerivativeForm) {
  const Eigen::MatrixXd A = NonNormalA();
  const Dataset data = LinearData(A, 40, 6.0, 0.02, 11);
  LyapunovOptions opt;
  opt.form = LyapunovForm::kDerivative;
  const LyapunovSummary s = SolveLyapunov(data, opt);
  SCOPED_TRACE(s.BriefReport());
  EXPECT_TRUE(s.certified);
  EXPECT_EQ(s.num_constraints, 40 * 301);  // every sample, including the last
  EXPECT_LT(MaxEig(A.transpose() * s.P + s.P * A), 0.0);
  // eta is the least -x'(A'P + PA)x / |x|^2 over the data, a subset of all
  // directions, so eta >= -lambda_max(A'P + PA) (1e-9: rounding).
  EXPECT_GE(s.eta, -MaxEig(A.transpose() * s.P + s.P * A) - 1e-9);

  const Dataset no_xdot = LinearData(A, 3, 1.0, 0.02, 11, false);
  EXPECT_THROW(SolveLyapunov(no_xdot, opt), Error);
}

TEST(LyapunovProgram, Invariants) {
  const Eigen::MatrixXd A = NonNormalA();
  const Dataset data = LinearData(A, 20, 4.0, 0.02, 21);
  const LyapunovSummary s = SolveLyapunov(data, {});
  ASSERT_TRUE(s.certified) << s.BriefReport();
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd X(1000, 3);
  for (int i = 0; i < X.rows(); ++i)
    for (int j = 0; j < 3; ++j) X(i, j) = normal(rng) * std::pow(10.0, (i % 7) - 3);
  const Eigen::VectorXd V = EvaluateV(s.P, X);
  for (int i = 0; i < X.rows(); ++i) EXPECT_GT(V(i), 0.0);
  EXPECT_EQ(EvaluateV(s.P, Eigen::MatrixXd::Zero(1, 3))(0), 0.0);

  ASSERT_EQ(static_cast<int>(s.margins.size()), s.num_constraints);
  double min_rate = std::numeric_limits<double>::infinity();
  for (const auto& m : s.margins) {
    min_rate = std::min(min_rate, m.rate);
    EXPECT_GE(m.margin, 0.0);
  }
  EXPECT_EQ(s.eta, min_rate);
  // Recompute a few margins by hand (relative 1e-9: double rounding of short sums).
  for (int idx : {0, 17, 999, s.num_constraints - 1}) {
    const auto& m = s.margins[idx];
    const Trajectory& tr = data.trajectories[m.trajectory];
    const Eigen::VectorXd x = tr.x.row(m.sample).transpose();
    const Eigen::VectorXd y = tr.x.row(m.sample + 1).transpose();
    const double dt = tr.t(m.sample + 1) - tr.t(m.sample);
    const double dv = x.dot(s.P * x) - y.dot(s.P * y);
    EXPECT_NEAR(m.rate, dv / (dt * x.squaredNorm()), 1e-9 * std::abs(m.rate) + 1e-12);
    EXPECT_NEAR(m.margin, dv - s.eta * dt * x.squaredNorm(), 1e-9 * std::abs(dv) + 1e-14);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(s.P);
  EXPECT_NEAR(s.k1, eig.eigenvalues().minCoeff(), 1e-12);
  EXPECT_NEAR(s.k2, eig.eigenvalues().maxCoeff(), 1e-12);
  EXPECT_LE(s.k2, 1.0 + 1e-6);
  EXPECT_DOUBLE_EQ(s.alpha, std::sqrt(s.k2 / s.k1));
  EXPECT_DOUBLE_EQ(s.lambda, s.eta / (2.0 * s.k2));
  EXPECT_DOUBLE_EQ(s.a, -s.sigma);
  EXPECT_LE(s.sigma, s.k1 + 1e-6);  // sigma is a lower bound on lambda_min (solver accuracy)
  // eta_solver agrees with the recomputed eta up to the generation tolerance.
  EXPECT_NEAR(s.eta, s.eta_solver, 1e-4 * s.rho);
  EXPECT_GT(s.solve_seconds, 0.0);
  EXPECT_GE(s.rounds, 1);
  EXPECT_GT(s.sdpa_iterations, 0);
  EXPECT_FALSE(s.BriefReport().empty());
}

TEST(LyapunovProgram, ScaleInvariance) {
  const Eigen::MatrixXd A = NonNormalA();
  const Dataset data = LinearData(A, 20, 4.0, 0.02, 31);
  const LyapunovSummary base = SolveLyapunov(data, {});
  ASSERT_TRUE(base.certified);

  Dataset big = data;
  for (auto& tr : big.trajectories) {
    tr.x *= 1000.0;
    tr.xdot *= 1000.0;
  }
  const LyapunovSummary sb = SolveLyapunov(big, {});
  EXPECT_EQ(sb.certified, base.certified);
  // The scaled problem SDPA sees is identical up to rounding of the data.
  EXPECT_LT((sb.P - base.P).norm(), 1e-6);
  EXPECT_NEAR(sb.eta, base.eta, 1e-6 * std::abs(base.eta));

  Dataset slow = data;  // same states, time stretched by 10
  for (auto& tr : slow.trajectories) {
    tr.t *= 10.0;
    tr.xdot /= 10.0;
  }
  const LyapunovSummary ss = SolveLyapunov(slow, {});
  EXPECT_EQ(ss.certified, base.certified);
  EXPECT_LT((ss.P - base.P).norm(), 1e-6);
  EXPECT_NEAR(ss.eta, base.eta / 10.0, 1e-6 * std::abs(base.eta));
  EXPECT_NEAR(ss.rho, base.rho / 10.0, 1e-12 * base.rho);
}

TEST(LyapunovProgram, ConstraintGenerationMatchesFullSolve) {
  const Eigen::MatrixXd A = NonNormalA();
  const Dataset data = LinearData(A, 30, 4.0, 0.02, 41);
  LyapunovOptions cg;
  cg.initial_working_set = 6;  // force several rounds
  const LyapunovSummary a = SolveLyapunov(data, cg);
  LyapunovOptions full;
  full.initial_working_set = data.num_pairs();
  const LyapunovSummary b = SolveLyapunov(data, full);
  SCOPED_TRACE(a.BriefReport());
  SCOPED_TRACE(b.BriefReport());
  EXPECT_GT(a.rounds, 1);
  EXPECT_EQ(b.rounds, 1);
  EXPECT_EQ(b.working_set_size, data.num_pairs());
  EXPECT_LT(a.working_set_size, data.num_pairs());
  EXPECT_TRUE(a.certified);
  EXPECT_TRUE(b.certified);
  // Objectives eta/rho + w sigma agree to the SDPA / generation tolerances (1e-5).
  const double w = cg.w;
  EXPECT_NEAR(a.eta_solver / a.rho + w * a.sigma, b.eta_solver / b.rho + w * b.sigma, 1e-5);
  EXPECT_NEAR(a.eta / a.rho, b.eta / b.rho, 1e-4);
}

// The built-in dense IPM and SDPA solve the same program: same optimum.
TEST(LyapunovProgram, DenseIpmMatchesSdpa) {
  for (int seed : {1, 2, 3}) {
    const Eigen::MatrixXd A = seed == 1 ? NonNormalA() : -RandomUnstable(4, seed).transpose();
    const Dataset data = LinearData(A, 20, 4.0, 0.02, seed);
    LyapunovOptions dense, sdpa;
    sdpa.solver = LyapunovSolver::kSdpa;
    const LyapunovSummary a = SolveLyapunov(data, dense);
    const LyapunovSummary b = SolveLyapunov(data, sdpa);
    SCOPED_TRACE(a.BriefReport());
    SCOPED_TRACE(b.BriefReport());
    EXPECT_EQ(a.solver_status, "pdOPT");
    EXPECT_EQ(a.solver_fallbacks, 0);
    EXPECT_EQ(a.certified, b.certified);
    // Objectives agree to the solver accuracies (1e-7) and generation tolerance (1e-6).
    EXPECT_NEAR(a.eta_solver / a.rho + a.sigma * dense.w, b.eta_solver / b.rho + b.sigma * sdpa.w,
                1e-5);
    EXPECT_NEAR(a.eta / a.rho, b.eta / b.rho, 1e-4);
  }
}

TEST(LyapunovProgram, OptionsValidation) {
  const Dataset data = LinearData(NonNormalA(), 2, 1.0, 0.02, 1);
  auto bad = [&](auto mutate) {
    LyapunovOptions o;
    mutate(o);
    EXPECT_THROW(o.Validate(), Error);
    EXPECT_THROW(SolveLyapunov(data, o), Error);
  };
  bad([](LyapunovOptions& o) { o.w = -1.0; });
  bad([](LyapunovOptions& o) { o.w = std::nan(""); });
  bad([](LyapunovOptions& o) { o.eta_tolerance = 0.0; });
  bad([](LyapunovOptions& o) { o.sigma_tolerance = -1.0; });
  bad([](LyapunovOptions& o) { o.sdpa_epsilon = 0.0; });
  bad([](LyapunovOptions& o) { o.sdpa_max_iterations = 0; });
  bad([](LyapunovOptions& o) { o.initial_working_set = -1; });
  bad([](LyapunovOptions& o) { o.max_rounds = 0; });
  bad([](LyapunovOptions& o) { o.generation_tolerance = 0.0; });
  bad([](LyapunovOptions& o) { o.min_state_norm = -1.0; });
  bad([](LyapunovOptions& o) { o.num_threads = -2; });
  EXPECT_NO_THROW(LyapunovOptions{}.Validate());

  // No usable constraint: every state below the noise floor.
  LyapunovOptions floor;
  floor.min_state_norm = 10.0;
  EXPECT_THROW(SolveLyapunov(data, floor), Error);
  // Invalid data.
  Dataset broken = data;
  broken.trajectories[0].t(1) = broken.trajectories[0].t(0);
  EXPECT_THROW(SolveLyapunov(broken, {}), Error);
}

TEST(LyapunovProgram, MinStateNormExcludesSamples) {
  const Dataset data = LinearData(NonNormalA(), 10, 8.0, 0.02, 3);
  LyapunovOptions o;
  o.min_state_norm = 0.05;
  const LyapunovSummary s = SolveLyapunov(data, o);
  EXPECT_GT(s.num_excluded, 0);
  EXPECT_EQ(s.num_constraints + s.num_excluded, data.num_pairs());
  EXPECT_TRUE(s.certified);
}

}  // namespace
}  // namespace cwp
