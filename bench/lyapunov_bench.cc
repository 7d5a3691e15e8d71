// Solve time of the Lyapunov program (SDPA + constraint generation) against the
// number of samples, for n = 4 and n = 32.
//
// Data: a stable random linear system xdot = A x (A = G / sqrt(n) shifted so that
// its largest real eigenvalue is -0.5, G standard normal, fixed seed), many short
// trajectories of 20 samples (dt = 0.05 s) from random unit-sphere starts. The
// argument is the number of decrease constraints (consecutive pairs).
//
//   ./lyapunov_bench                       # all sizes, a few minutes
//   ./lyapunov_bench --benchmark_filter=n32
#include <benchmark/benchmark.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <random>

#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/lyapunov/policy_evaluation.h"
#include "cwp/systems/linear_trajectories.h"

namespace {

cwp::Dataset StableData(int n, int num_pairs, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd G(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) G(i, j) = normal(rng) / std::sqrt(static_cast<double>(n));
  const double re = Eigen::EigenSolver<Eigen::MatrixXd>(G).eigenvalues().real().maxCoeff();
  const Eigen::MatrixXd A = G - (re + 0.5) * Eigen::MatrixXd::Identity(n, n);
  const int len = 20;
  const int num_traj = (num_pairs + len - 2) / (len - 1);
  return cwp::SampleLinearTrajectories(A, num_traj, len, 0.05, seed + 1, /*with_xdot=*/false);
}

void BM_Lyapunov(benchmark::State& state, int n, cwp::LyapunovSolver solver) {
  const int samples = static_cast<int>(state.range(0));
  const cwp::Dataset data = StableData(n, samples, 1234 + n);
  cwp::LyapunovSummary s;
  for (auto _ : state) {
    cwp::LyapunovOptions options;
    options.solver = solver;
    s = cwp::SolveLyapunov(data, options);
    // DoNotOptimize on a double lvalue corrupts it with this benchmark version's
    // "+m,r" asm constraint (seen: eta read back as 6.9e-310); pass a pointer.
    benchmark::DoNotOptimize(s.P.data());
  }
  state.counters["constraints"] = s.num_constraints;
  state.counters["rounds"] = s.rounds;
  state.counters["working_set"] = s.working_set_size;
  state.counters["iters"] = s.sdpa_iterations;
  state.counters["fallbacks"] = s.solver_fallbacks;
  state.counters["certified"] = s.certified ? 1 : 0;
  char label[96];
  std::snprintf(label, sizeof(label), "%s eta/rho=%.3g k1=%.2g", s.solver_status.c_str(),
                s.eta / s.rho, s.k1);
  state.SetLabel(label);
}

void BM_Lyapunov_n4(benchmark::State& state) {
  BM_Lyapunov(state, 4, cwp::LyapunovSolver::kDenseIpm);
}
void BM_Lyapunov_n32(benchmark::State& state) {
  BM_Lyapunov(state, 32, cwp::LyapunovSolver::kDenseIpm);
}
// SDPA for reference (its LP-block Schur loop makes n = 32 slow: ~80 s at 30000).
void BM_LyapunovSdpa_n4(benchmark::State& state) {
  BM_Lyapunov(state, 4, cwp::LyapunovSolver::kSdpa);
}
void BM_LyapunovSdpa_n32(benchmark::State& state) {
  BM_Lyapunov(state, 32, cwp::LyapunovSolver::kSdpa);
}

BENCHMARK(BM_Lyapunov_n4)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kSecond)
    ->Iterations(1);
// 30000 is the target point (< 30 s on 2 cores).
BENCHMARK(BM_Lyapunov_n32)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(30000)
    ->Arg(100000)
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

BENCHMARK(BM_LyapunovSdpa_n4)->Arg(1000)->Arg(100000)->Unit(benchmark::kSecond)->Iterations(1);
BENCHMARK(BM_LyapunovSdpa_n32)->Arg(1000)->Unit(benchmark::kSecond)->Iterations(1);

// The joint policy evaluation (policy_evaluation.h) at the latent space's size:
// xdot = A x + B u (A as above, B (n x 3) standard normal / sqrt(n)) under
// u = -B'x plus held exploration (0.3, held 5 samples), trajectories of 20
// samples; the argument is the number of pairs. Rate form (bisection) and norm
// form (one SDP).
void BM_PolicyEvaluation(benchmark::State& state, int n, cwp::DecreaseForm form) {
  const int pairs = static_cast<int>(state.range(0));
  std::mt19937_64 rng(77 + n);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd G(n, n), B(n, 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) G(i, j) = normal(rng) / std::sqrt(static_cast<double>(n));
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 3; ++j) B(i, j) = normal(rng) / std::sqrt(static_cast<double>(n));
  const double re = Eigen::EigenSolver<Eigen::MatrixXd>(G).eigenvalues().real().maxCoeff();
  const Eigen::MatrixXd A = G - (re + 0.5) * Eigen::MatrixXd::Identity(n, n);
  const Eigen::MatrixXd K = -B.transpose();
  cwp::Dataset d;
  d.n = n;
  d.m = 3;
  const int len = 20, dt_sub = 10;
  const double dt = 0.05;
  for (int k = 0; k * (len - 1) < pairs; ++k) {
    cwp::Trajectory t;
    t.label = std::string("t").append(std::to_string(k));
    t.t.resize(len);
    t.x.resize(len, n);
    t.u.resize(len, 3);
    Eigen::VectorXd x(n);
    for (int i = 0; i < n; ++i) x(i) = normal(rng);
    x /= x.norm();
    Eigen::Vector3d xi = Eigen::Vector3d::Zero();
    for (int j = 0; j < len; ++j) {
      if (j % 5 == 0)
        for (int a = 0; a < 3; ++a) xi(a) = 0.3 * normal(rng);
      const Eigen::VectorXd u = K * x + xi;
      t.t(j) = dt * j;
      t.x.row(j) = x.transpose();
      t.u.row(j) = u.transpose();
      for (int s = 0; s < dt_sub; ++s) x += (dt / dt_sub) * (A * x + B * u);
    }
    d.trajectories.push_back(std::move(t));
  }
  cwp::PolicyEvaluationOptions o;
  o.form = form;
  const cwp::PolicyFunction policy = [K](const Eigen::MatrixXd& X) {
    return Eigen::MatrixXd(X * K.transpose());
  };
  cwp::PolicyEvaluation e;
  for (auto _ : state) e = cwp::EvaluatePolicy(d, policy, o);
  state.counters["certified"] = e.certified ? 1 : 0;
  state.counters["solves"] = e.solves;
  state.counters["fit_rms_over_vdot_rms"] = e.b_rms / e.vdot_rms;
  state.counters["eta"] = e.eta;  // in the form's own units [1/s]
  state.counters["k1"] = e.k1;    // lambda_min(P): certified needs it above sigma_tolerance
}
void BM_PolicyEvaluationRate_n32(benchmark::State& s) {
  BM_PolicyEvaluation(s, 32, cwp::DecreaseForm::kRate);
}
void BM_PolicyEvaluationNorm_n32(benchmark::State& s) {
  BM_PolicyEvaluation(s, 32, cwp::DecreaseForm::kNorm);
}
BENCHMARK(BM_PolicyEvaluationRate_n32)
    ->Arg(2000)
    ->Arg(6000)
    ->Unit(benchmark::kSecond)
    ->Iterations(1);
BENCHMARK(BM_PolicyEvaluationNorm_n32)
    ->Arg(2000)
    ->Arg(6000)
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
