// The strict Lyapunov program of Algorithm 1: rows from consecutive samples,
// solved by the shared row program (row_program.h).
// See lyapunov_program.h for the program.
#include "cwp/lyapunov/lyapunov_program.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <numeric>
#include <sstream>
#include <thread>

#include "cwp/core/error.h"
#include "cwp/lyapunov/lyapunov_json.h"
#include "cwp/lyapunov/row_program.h"

namespace cwp {

void LyapunovOptions::Validate() const { LyapunovOptionsTable().Check(*this); }

std::string LyapunovSummary::BriefReport() const {
  char buf[512];
  std::snprintf(
      buf, sizeof(buf),
      "lyapunov: %s eta=%.4g/s (rho=%.4g/s) k1=%.4g k2=%.4g alpha=%.4g lambda=%.4g/s "
      "satisfied=%.4f constraints=%d working=%d rounds=%d iters=%d fallbacks=%d status=%s %.3fs",
      certified ? "certified" : "NOT certified", eta, rho, k1, k2, alpha, lambda,
      satisfied_fraction, num_constraints, working_set_size, rounds, sdpa_iterations,
      solver_fallbacks, solver_status.c_str(), solve_seconds);
  std::string out = buf;
  // lambda_max(P) is 1 at the optimum unless no P >= 0 decreases on every pair:
  // then the best the program can do is P -> 0 with eta -> 0.
  if (!certified && k2 < 1e-3)
    out += " (P collapsed to ~0: no quadratic V decreases between every pair of samples)";
  if (num_excluded > 0) out += " excluded=" + std::to_string(num_excluded);
  if (num_violations > 0 && !worst.empty()) {
    char v[200];
    std::snprintf(v, sizeof(v), " violations=%d (worst rate %.3g/s at trajectory %d, sample %d)",
                  num_violations, worst.front().rate, worst.front().trajectory,
                  worst.front().sample);
    out += v;
  }
  return out;
}

Eigen::VectorXd EvaluateV(const Eigen::MatrixXd& P, const Eigen::MatrixXd& x) {
  CWP_THROW_IF(P.rows() != P.cols() || x.cols() != P.rows(), "EvaluateV: P is ", P.rows(), "x",
               P.cols(), " but x has ", x.cols(), " columns");
  return ((x * P).array() * x.array()).rowwise().sum().matrix();
}

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// The constraints in scaled, per-row normalized form. Row r of the program reads
//   value_r(P) - eta' >= 0,
//   value_r(P) = -s_r (2 x_r'P d_r + delta d_r'P d_r),
// with x_r the scaled state, d_r = x_{r+1} - x_r (difference form, delta = 1) or
// the scaled xdot_r (derivative form, delta = 0), s_r = 1 / (rho dt_r |x_r|^2)
// (dt_r = 1 for the derivative form), eta' = eta / rho. Writing x'Px - y'Py as
// -(2 x'P d + d'P d) avoids cancellation between the two nearly equal quadratics.
struct Constraints {
  int n = 0;
  bool difference = true;
  Eigen::MatrixXd X;      // (N x n) scaled x_r
  Eigen::MatrixXd D;      // (N x n) scaled d_r
  Eigen::VectorXd s;      // (N)
  Eigen::VectorXd dt;     // (N) [s], 1 for the derivative form
  Eigen::VectorXd norm2;  // (N) |x_r|^2 in original units
  std::vector<int> traj, sample;
  int size() const { return static_cast<int>(X.rows()); }

  // value_r(P) for all rows (P in the scaled coordinates; P is scale-free anyway).
  Eigen::VectorXd Values(const Eigen::MatrixXd& P) const {
    Eigen::MatrixXd XP = X * P;
    Eigen::VectorXd q = 2.0 * (XP.array() * D.array()).rowwise().sum().matrix();
    if (difference) q += ((D * P).array() * D.array()).rowwise().sum().matrix();
    return -(s.array() * q.array()).matrix();
  }
};

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

}  // namespace

double StateNormFloor(const Dataset& data, const LyapunovOptions& options) {
  double largest = 0.0;
  for (const Trajectory& tr : data.trajectories)
    if (tr.x.rows() > 0) largest = std::max(largest, tr.x.rowwise().norm().maxCoeff());
  return std::max(options.min_state_norm, options.min_state_norm_relative * largest);
}

namespace {

// Builds the rows from the data; fills rho and num_excluded.
Constraints BuildConstraints(const Dataset& data, const LyapunovOptions& options, double* rho,
                             int* num_excluded) {
  const int n = data.n;
  Constraints c;
  c.n = n;
  c.difference = options.form == LyapunovForm::kDifference;
  int count = 0;
  for (const Trajectory& tr : data.trajectories) count += c.difference ? tr.size() - 1 : tr.size();
  c.X.resize(count, n);
  c.D.resize(count, n);
  c.dt.resize(count);
  c.norm2.resize(count);
  c.traj.reserve(count);
  c.sample.reserve(count);
  int r = 0;
  int excluded = 0;
  std::vector<double> rates;
  rates.reserve(count);
  const double floor = StateNormFloor(data, options);
  const double floor2 = floor * floor;
  for (int k = 0; k < static_cast<int>(data.trajectories.size()); ++k) {
    const Trajectory& tr = data.trajectories[k];
    const int last = c.difference ? tr.size() - 1 : tr.size();
    for (int i = 0; i < last; ++i) {
      const double nx2 = tr.x.row(i).squaredNorm();
      if (!(nx2 > 0.0) || nx2 < floor2) {
        ++excluded;
        continue;
      }
      c.X.row(r) = tr.x.row(i);
      if (c.difference) {
        c.D.row(r) = tr.x.row(i + 1) - tr.x.row(i);
        c.dt(r) = tr.t(i + 1) - tr.t(i);
      } else {
        c.D.row(r) = tr.xdot.row(i);
        c.dt(r) = 1.0;
      }
      c.norm2(r) = nx2;
      rates.push_back(c.D.row(r).norm() / (c.dt(r) * std::sqrt(nx2)));
      c.traj.push_back(k);
      c.sample.push_back(i);
      ++r;
    }
  }
  c.X.conservativeResize(r, n);
  c.D.conservativeResize(r, n);
  c.dt.conservativeResize(r);
  c.norm2.conservativeResize(r);
  CWP_THROW_IF(r == 0, "lyapunov program: no usable constraint (", count, " candidate samples, ",
               excluded, " excluded by |x| <= 0 or min_state_norm=", options.min_state_norm, ")");
  double scale = Median(rates);
  if (!(scale > 0.0)) {
    scale = std::accumulate(rates.begin(), rates.end(), 0.0) / static_cast<double>(rates.size());
  }
  CWP_THROW_IF(!(scale > 0.0) || !std::isfinite(scale),
               "lyapunov program: the data do not move (rate scale rho=", scale,
               "), nothing to certify");
  // State scaling by 1/rms(|x|).
  const double rms = std::sqrt(c.norm2.mean());
  c.X /= rms;
  c.D /= rms;
  c.s = (1.0 / (scale * c.dt.array() * c.X.rowwise().squaredNorm().array())).matrix();
  *rho = scale;
  *num_excluded = excluded;
  return c;
}

// The strict program's rows for the shared solver: a_r' p = value_r(P).
class StrictRows final : public internal::ProgramRows {
 public:
  explicit StrictRows(const Constraints& c) : c_(c) {}
  int n() const override { return c_.n; }
  int size() const override { return c_.size(); }
  Eigen::VectorXd Values(const Eigen::MatrixXd& P) const override { return c_.Values(P); }
  // Coefficient of P_ij (i<j) in x'P d is x_i d_j + x_j d_i; of P_ii, x_i d_i.
  Eigen::MatrixXd Coefficients(const std::vector<int>& working) const override {
    const int n = c_.n, np = internal::SvecSize(n), W = static_cast<int>(working.size());
    const double delta = c_.difference ? 1.0 : 0.0;
    Eigen::MatrixXd A(W, np);
    for (int r = 0; r < W; ++r) {
      const int row = working[r];
      const double s = c_.s(row);
      const auto x = c_.X.row(row);
      const auto d = c_.D.row(row);
      int k = 0;
      for (int i = 0; i < n; ++i) {
        for (int j = i; j < n; ++j, ++k) {
          A(r, k) = i == j ? -s * (2.0 * x(i) * d(i) + delta * d(i) * d(i))
                           : -s * (2.0 * (x(i) * d(j) + x(j) * d(i)) + delta * 2.0 * d(i) * d(j));
        }
      }
    }
    return A;
  }

 private:
  const Constraints& c_;
};

}  // namespace

LyapunovSummary SolveLyapunov(const Dataset& data, const LyapunovOptions& options) {
  const auto t0 = Clock::now();
  options.Validate();
  data.Validate("lyapunov data");
  CWP_THROW_IF(data.n < 1, "lyapunov program: state dimension must be >= 1, got ", data.n);
  if (options.form == LyapunovForm::kDerivative) {
    bool all_xdot = data.has_xdot;
    for (const Trajectory& tr : data.trajectories) {
      all_xdot = all_xdot && tr.xdot.rows() == tr.size() && tr.xdot.cols() == data.n;
    }
    CWP_THROW_IF(!all_xdot,
                 "lyapunov program: the derivative form needs measured xdot (dx columns), "
                 "but the data set has none");
  }

  LyapunovSummary out;
  const Constraints c = BuildConstraints(data, options, &out.rho, &out.num_excluded);
  out.state_norm_floor = StateNormFloor(data, options);
  const int N = c.size();
  const int n = c.n;
  out.num_constraints = N;

  const internal::ProgramSolution sol = internal::SolveProgram(StrictRows(c), options);
  out.rounds = sol.rounds;
  out.sdpa_iterations = sol.iterations;
  out.solver_fallbacks = sol.fallbacks;
  out.working_set_size = sol.working_set_size;
  out.solver_status = sol.status;
  out.eta_solver = sol.eta_scaled * out.rho;
  out.sigma = sol.sigma;
  out.a = -sol.sigma;

  // Exact normalization lambda_max(P) <= 1 (the constraints are homogeneous in P).
  Eigen::MatrixXd P = 0.5 * (sol.P + sol.P.transpose());
  if (!P.allFinite()) P.setZero(n, n);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(P, Eigen::EigenvaluesOnly);
  double k2 = eig.eigenvalues().maxCoeff();
  if (k2 > 1.0) {
    P /= k2;
    eig.compute(P, Eigen::EigenvaluesOnly);
    k2 = eig.eigenvalues().maxCoeff();
  }
  const double k1 = eig.eigenvalues().minCoeff();
  out.P = P;
  out.k1 = k1;
  out.k2 = k2;

  // Exact eta from P on the full data, margins in original units.
  const Eigen::VectorXd rates = c.Values(P) * out.rho;
  out.eta = rates.minCoeff();
  out.margins.resize(N);
  int satisfied = 0;
  const double rate_floor = options.eta_tolerance * out.rho;
  for (int r = 0; r < N; ++r) {
    LyapunovSampleMargin& mg = out.margins[r];
    mg.trajectory = c.traj[r];
    mg.sample = c.sample[r];
    mg.rate = rates(r);
    mg.margin = (rates(r) - out.eta) * c.dt(r) * c.norm2(r);
    if (rates(r) > rate_floor) ++satisfied;
  }
  out.satisfied_fraction = static_cast<double>(satisfied) / N;
  out.num_violations = N - satisfied;
  {
    std::vector<int> order(N);
    std::iota(order.begin(), order.end(), 0);
    const int k = std::min(N, 10);
    std::partial_sort(order.begin(), order.begin() + k, order.end(),
                      [&](int a, int b) { return rates(a) < rates(b); });
    for (int i = 0; i < k; ++i) out.worst.push_back(out.margins[order[i]]);
  }
  out.certified =
      sol.usable && out.eta > rate_floor && k1 > options.sigma_tolerance && satisfied == N;
  if (out.certified) {
    out.alpha = std::sqrt(k2 / k1);
    out.lambda = out.eta / (2.0 * k2);
  }
  out.solve_seconds = Seconds(t0, Clock::now());
  return out;
}

}  // namespace cwp
